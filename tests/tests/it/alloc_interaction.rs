//! The interaction layer's hot path allocates nothing on the heap.
//!
//! One test per binary: the counting allocator is global to the process.

use nalgebra::Vector3;
use sonoservo_features::{FeatureOptions, GradientOneOptions, gradient_one_fit_ordered};
use sonoservo_geometry::{ContourPoint, Egg, PlaneMap, Section, pose::pose_from_rpy};
use sonoservo_interaction::{Interaction, parameter_jacobian, params_from_pose};

#[test]
fn section_contour_fit_and_interaction_do_not_allocate() {
    let egg = Egg::paper();
    let s_m_o = pose_from_rpy(
        &Vector3::new(-0.010, -0.040, 0.003),
        &Vector3::new(-20f64, 30.0, -40.0).map(f64::to_radians),
    );
    let o_m_b = pose_from_rpy(
        &Vector3::new(-0.01, -0.01, -0.01),
        &Vector3::new(-0.17, -0.17, -0.17),
    );
    let s_m_b = s_m_o * o_m_b;
    let x = params_from_pose(&o_m_b.inverse());
    let opts = FeatureOptions::default();
    let fit = GradientOneOptions::default();
    let mut contour = [ContourPoint::default(); 20];
    let mut points = [nalgebra::Point2::origin(); 20];
    let (checksum, allocations) = sonoservo_tests::count_allocations(|| {
        let mut checksum = 0.0;
        for _ in 0..1000 {
            let section = Section::new(&egg, &s_m_o).unwrap();
            section.contour_into(None, &mut contour).unwrap();
            for (p, c) in points.iter_mut().zip(contour.iter()) {
                *p = c.point;
            }
            let f = gradient_one_fit_ordered(&points, &fit).unwrap();
            let i = Interaction::of_plane(&egg, &PlaneMap::new(&s_m_o).unwrap(), &opts).unwrap();
            let (_, j) = parameter_jacobian(&egg, &s_m_b, &x, &opts).unwrap();
            checksum += i.matrix[(0, 3)] + j[(1, 1)] + f.rcond;
        }
        checksum
    });
    assert!(checksum.is_finite());
    // The counter does see allocations on this thread.
    assert!(sonoservo_tests::count_allocations(|| Vec::<u8>::with_capacity(8)).1 >= 1);
    assert_eq!(allocations, 0, "heap allocations in 1000 iterations");
}
