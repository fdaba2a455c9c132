//! sonoservo's end-to-end, property and allocation tests, as one test
//! binary (each integration-test file would be another link): one module
//! per concern. Run one with `cargo test -p sonoservo-tests --test it MODULE`.

// Counts allocations per thread, only inside `count_allocations`: the
// other tests of this binary run as under the system allocator.
#[global_allocator]
static GLOBAL: sonoservo_tests::Counting = sonoservo_tests::Counting;

mod alloc_frame;
mod alloc_interaction;
mod alloc_node;
mod alloc_servo;
mod bmode;
mod bmode_bodies;
mod bmode_loop;
mod bmode_motion;
mod estimation;
mod exploration;
mod features;
mod geometry;
mod hostile;
mod igtl_faults;
mod igtl_hostile;
mod igtl_loop;
mod interaction;
mod lm_mgh;
mod lm_nist;
mod moments;
mod moments_servo;
mod registration;
mod registration_servo;
mod safety;
mod scenario_values;
mod simus;
mod simus_estimation;
mod simus_speckle;
mod soak;
mod stl;
mod sweep;
mod tasks;
mod weak_edges;
