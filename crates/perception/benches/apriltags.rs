//! Criterion benchmark of AprilTag detection on a Zivid-sized frame (1944×1200): exp2b's Hanoi
//! tower seen from the top vantage point, grey conversion and detector set-up included.

// `criterion_group!` defines an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use graspgraph_perception::apriltags::detect_apriltags;
use graspgraph_sim::render::{RenderOptions, look_at, render};
use graspgraph_sim::scenario::Scenario;
use graspgraph_types::Intrinsics;
use std::hint::black_box;

fn apriltags(c: &mut Criterion) {
    let trial = Scenario::embedded("exp2b")
        .and_then(|s| s.nominal(0))
        .expect("exp2b lays out");
    let top = &trial.vantage_points[0];
    let frame = render(
        &trial.world,
        &look_at(top.camera_position, top.look_at),
        &Intrinsics::zivid2(),
        &RenderOptions::default(),
    );
    let found = detect_apriltags(&frame).expect("detector").len();
    assert!(
        found >= 3,
        "the bases' and the top disc's tags are seen, not {found}"
    );
    c.bench_function("detect_apriltags_1944x1200", |b| {
        b.iter(|| detect_apriltags(black_box(&frame)).expect("detector"))
    });
}

criterion_group!(benches, apriltags);
criterion_main!(benches);
