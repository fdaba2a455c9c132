//! The servo node's steady state allocates nothing: frames and poses read
//! from the socket, the contour tracked, the on-line estimator and law of
//! `scenarios/task2-bmode.toml` stepped, the command encoded and sent,
//! 200 frames under the counting allocator (the peer's thread is not
//! counted).

use sonoservo_tests::count_allocations;
use sonoservo_tests::igtl::{endless_task2_bmode, node_with_replaying_peer};

#[test]
fn the_nodes_steady_state_allocates_nothing() {
    let sc = endless_task2_bmode().unwrap();
    let (mut node, mut link, peer) = node_with_replaying_peer(&sc, 4, 400).unwrap();
    let mut step = |node: &mut sonoservo_node::Node, frames: usize| {
        while node.frames() < frames {
            node.poll(&mut link, |_| true, |_| {}).unwrap();
        }
    };
    // Warm-up: the estimator's window and keyframes fill, the buffers grow
    // to a frame's size.
    step(&mut node, 100);
    let ((), n) = count_allocations(|| step(&mut node, 300));
    assert_eq!(n, 0, "{n} allocations in 200 frames");
    assert!(node.fault().is_none(), "{:?}", node.fault());
    assert!(node.latency.is_some() && node.twist().norm() > 0.0);
    drop(link);
    let _ = peer.join();
}
