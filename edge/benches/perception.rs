//! Perception speed on 640 × 480 rendered frames (issue targets: tracking
//! frame ≤ 2 ms, environment update with a new object ≤ 10 ms, ICP on
//! ~2,000 points ≤ 1 ms; one core).
//!
//! `cargo bench -p proact-edge --bench perception`

use std::collections::HashMap;
use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_edge::perception::estimator::{Estimator, EstimatorParams, Proprioception};
use proact_edge::perception::mask::Mask;
use proact_edge::perception::pose::{self, IcpParams, Model};
use proact_edge::perception::segment::{ErrorModel, FrameView, Segmenter, SimSegmenter, SimTruth};
use proact_model::camera::Camera;
use proact_model::{arm, objects};
use proact_protocol::RobotId;
use proact_sim::render::{Frame, Instance, Renderer};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

/// S1 plus two more objects: six on the table.
fn six_objects() -> Scenario {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
    let text = std::fs::read_to_string(&p).expect("S1")
        + "\n[[object]]\nkind = \"apple\"\nat = [0.65, 0.15]\n\n[[object]]\nkind = \"sugar_box\"\nat = [0.66, -0.05]\nyaw_deg = 20\n";
    Scenario::parse(&text, &p).expect("valid")
}

fn bench(c: &mut Criterion) {
    let s = six_objects();
    let world = World::new(&s, 30.0);
    let camera = Camera::default_tabletop();
    let mut frame = Frame::new(camera.width, camera.height);
    Renderer::new(camera, 0.0, 0).render(&world, &mut frame);
    let labels: HashMap<u32, &'static str> = world
        .objects
        .iter()
        .map(|o| (o.uid, o.kind.label))
        .collect();
    let view = FrameView {
        width: frame.width,
        height: frame.height,
        rgb: &frame.rgb,
        depth: &frame.depth,
        sim: Some(SimTruth {
            instance: &frame.instance,
            labels: &labels,
            region: None,
            object_base: proact_sim::render::OBJECT_BASE,
        }),
    };
    let robot = Proprioception {
        tcp: arm::tcp(&world.q),
        grasped: false,
    };
    let containers = world.truth(&RobotId::new("r1").expect("id"), 0).containers;

    c.bench_function("sim segmentation (6 objects)", |b| {
        let mut seg = SimSegmenter::new(ErrorModel::default(), 60, 0);
        b.iter(|| black_box(seg.segment(&view).expect("segments")));
    });

    // The built-in learned segmenter on the same frame's pixels, one
    // ONNX Runtime thread (issue 18: ≤ 40 ms; the whole frame ≤ 50 ms).
    // Skipped where ONNX Runtime is not found.
    match proact_edge::perception::onnx::OnnxSegmenter::builtin(
        &[],
        proact_edge::perception::onnx::SCORE_THRESHOLD,
        0.5,
    ) {
        Ok(mut seg) => {
            let pixels = FrameView { sim: None, ..view };
            let found = seg.segment(&pixels).expect("segments").len();
            c.bench_function(
                &format!("onnx segmentation, built-in model ({found} of 6 found)"),
                |b| b.iter(|| black_box(seg.segment(&pixels).expect("segments"))),
            );
            c.bench_function("tracking frame on the built-in model (6 objects)", |b| {
                let params = EstimatorParams {
                    update_every: u32::MAX,
                    ..EstimatorParams::default()
                };
                let mut est = Estimator::new(
                    params,
                    proact_edge::perception::onnx::OnnxSegmenter::builtin(
                        &[],
                        proact_edge::perception::onnx::SCORE_THRESHOLD,
                        0.5,
                    )
                    .expect("loads"),
                    camera,
                    containers.clone(),
                );
                est.step(&pixels, &robot, 0.0).expect("first frame");
                let mut t = 0.0;
                b.iter(|| {
                    t += 1.0 / 30.0;
                    black_box(est.step(&pixels, &robot, t).expect("steps"))
                });
            });
        }
        Err(e) => eprintln!("onnx benches skipped: {e}"),
    }

    // Tracking frames: everything already tracked, no update in the frame.
    c.bench_function(
        "tracking frame (segmentation + association, 6 objects)",
        |b| {
            let params = EstimatorParams {
                update_every: u32::MAX,
                ..EstimatorParams::default()
            };
            let mut est = Estimator::new(
                params,
                SimSegmenter::new(ErrorModel::default(), 60, 0),
                camera,
                containers.clone(),
            );
            est.step(&view, &robot, 0.0).expect("first frame");
            assert_eq!(est.tracks().len(), 6);
            let mut t = 0.0;
            b.iter(|| {
                t += 1.0 / 30.0;
                black_box(est.step(&view, &robot, t).expect("steps"))
            });
        },
    );

    // Environment update in which one of the six is new: detection, CMR on
    // every detection, ICP initialisation of the new object.
    c.bench_function("environment update with one new object (6 objects)", |b| {
        let params = EstimatorParams {
            update_every: 1,
            ..EstimatorParams::default()
        };
        let five = {
            let mut w = world.clone();
            let last = w.objects.last().expect("objects").uid;
            w.objects.retain(|o| o.uid != last);
            let mut f = Frame::new(camera.width, camera.height);
            Renderer::new(camera, 0.0, 0).render(&w, &mut f);
            f
        };
        let five_view = FrameView {
            rgb: &five.rgb,
            depth: &five.depth,
            sim: Some(SimTruth {
                instance: &five.instance,
                labels: &labels,
                region: None,
                object_base: proact_sim::render::OBJECT_BASE,
            }),
            ..view
        };
        b.iter_batched(
            || {
                let mut est = Estimator::new(
                    params,
                    SimSegmenter::new(ErrorModel::default(), 60, 0),
                    camera,
                    containers.clone(),
                );
                est.step(&five_view, &robot, 0.0).expect("five");
                est
            },
            |mut est| {
                let r = est.step(&view, &robot, 1.0 / 30.0).expect("steps");
                assert_eq!(r.added.len(), 1);
                black_box(r)
            },
            criterion::BatchSize::LargeInput,
        );
    });

    // ICP refinement on about 2,000 depth points (the mustard bottle).
    let mustard = world
        .objects
        .iter()
        .find(|o| o.kind.label == "mustard_bottle")
        .expect("mustard");
    let px: Vec<u32> = (0..frame.instance.len() as u32)
        .filter(|&i| Instance::decode(frame.instance[i as usize]) == Instance::Object(mustard.uid))
        .collect();
    let mask = Mask::from_indices(frame.width, frame.height, px);
    let points = pose::back_project(&mask, &frame.depth, &camera, 2000);
    let model = Model::of(objects::object("mustard_bottle").expect("known"));
    let init = Isometry3::from_parts(
        Translation3::from(mustard.pose.translation.vector + Vector3::new(0.01, -0.008, 0.005)),
        mustard.pose.rotation * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1),
    );
    eprintln!(
        "ICP on {} points, model of {} points",
        points.len(),
        model.points.len()
    );
    c.bench_function("ICP refinement (~2000 points, 1 cm / 6 deg off)", |b| {
        b.iter(|| black_box(pose::icp(&model, &points, init, IcpParams::default())))
    });
    c.bench_function("pose from scratch (new object, 17 hypotheses)", |b| {
        let eye = camera.base_from_camera.translation.vector.into();
        b.iter(|| {
            black_box(pose::estimate(
                &model,
                &points,
                &eye,
                None,
                IcpParams::default(),
            ))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
