//! The servo node's latency on localhost: from the last byte of a
//! 576 × 768 uint8 IMAGE received to the first byte of its command sent
//! (decode, contour tracking, the on-line estimator of
//! `scenarios/task2-bmode.toml` and the ESM law, encoding).
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use sonoservo_tests::igtl::{endless_task2_bmode, node_with_replaying_peer};

fn bench(c: &mut Criterion) {
    let sc = endless_task2_bmode().unwrap();
    let (mut node, mut link, _peer) = node_with_replaying_peer(&sc, 4, usize::MAX).unwrap();
    // Warm up: the estimator's window fills, the buffers reach their size.
    while node.frames() < 50 {
        node.poll(&mut link, |_| true, |_| {}).unwrap();
    }
    c.bench_function("node: IMAGE in to command out, 576x768 uint8", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let k = node.frames();
                while node.frames() == k {
                    node.poll(&mut link, |_| true, |_| {}).unwrap();
                }
                total += node.latency.expect("a stepped frame");
            }
            total
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(50).measurement_time(Duration::from_secs(10));
    targets = bench
}
criterion_main!(benches);
