//! Rendering speed: a 640×480 frame of S1 with the arm in view, one core.
//!   cargo bench -p proact-sim --bench render      (target ≤ 10 ms)

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use proact_model::camera::Camera;
use proact_sim::render::{Frame, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

fn bench(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
    let s = Scenario::load(&path).expect("S1");
    let mut w = World::new(&s, 30.0);
    // Reach over the table so that the arm is in the middle of the view.
    w.set_joints([0.0, 0.3, 0.0, -1.9, 0.0, 2.2, 0.8]);
    let cam = Camera::default_tabletop();
    let mut r = Renderer::new(cam, 0.0, 0);
    let mut f = Frame::new(cam.width, cam.height);
    c.bench_function("render/s1_640x480_arm_in_view", |b| {
        b.iter(|| {
            r.render(black_box(&w), &mut f);
            black_box(f.depth[1000])
        })
    });
    let mut noisy = Renderer::new(cam, 0.001, 1);
    c.bench_function("render/s1_640x480_with_depth_noise", |b| {
        b.iter(|| noisy.render(black_box(&w), &mut f))
    });
}

criterion_group!(render, bench);
criterion_main!(render);
