//! Motion and monitor speed (issue targets, one core: IK ≤ 20 µs; a pick or
//! place motion plan with collision checks ≤ 1 ms; one monitor tick ≤ 50 µs).
//!
//! `cargo bench -p proact-edge --bench motion`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proact_edge::collision::{Hand, Scene};
use proact_edge::monitor::{Moment, Monitor, MonitorMode};
use proact_edge::motion::{Planner, hang_of};
use proact_model::{arm, ik};
use proact_protocol::RobotId;
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

fn bench(c: &mut Criterion) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/scenarios/S1.toml");
    let s = Scenario::load(&p).expect("S1");
    let w = World::new(&s, 30.0);
    let state = w.truth(&RobotId::new("r1").expect("id"), 0);

    // IK from the current configuration to a pose 2 cm away (a waypoint)
    // and to a pose across the table (a cold solve).
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let here = arm::tcp(&w.q).translation.vector;
    let near = Isometry3::from_parts(
        Translation3::from(here + Vector3::new(0.02, 0.0, 0.0)),
        down,
    );
    let far = Isometry3::from_parts(Translation3::new(0.45, -0.35, 0.15), down);
    c.bench_function("IK, waypoint 2 cm away", |b| {
        b.iter(|| black_box(ik::solve(&near, &w.q).expect("reachable")))
    });
    c.bench_function("IK, pose across the table", |b| {
        b.iter(|| black_box(ik::solve(&far, &w.q).expect("reachable")))
    });

    // As the agent plans: release spots weigh what they hide from the
    // work cell's camera.
    let eye = proact_model::camera::Camera::default_tabletop()
        .base_from_camera
        .translation
        .vector;
    let planner = Planner::new(proact_edge::motion::MotionParams {
        camera_eye: Some(eye.into()),
        ..Default::default()
    });
    let cube = state.objects[0].id;
    c.bench_function("pick motion plan with collision checks", |b| {
        b.iter(|| black_box(planner.pick(&w.q, &state, cube).expect("plans")))
    });
    // The same with its trajectories timed (time-optimal, jerk-limited):
    // the timing is computed on first use, so a planner's discarded
    // candidates never pay for it; an executed motion does, once.
    c.bench_function("pick motion plan, trajectories timed", |b| {
        b.iter(|| {
            let m = planner.pick(&w.q, &state, cube).expect("plans");
            black_box(m.duration())
        })
    });
    let pick = planner.pick(&w.q, &state, cube).expect("plans");
    let mut held = state.clone();
    held.gripper.holding = Some(cube);
    held.objects[0].location = proact_protocol::Location::Gripper;
    // Where the pick left it: 3 cm of it between the fingertips.
    let tcp = arm::tcp(&pick.end).translation.vector;
    held.objects[0].pose.p = [tcp.x, tcp.y, tcp.z + 0.03 - 0.025];
    let bin = state.containers[0].clone();
    c.bench_function("place motion plan with collision checks", |b| {
        b.iter(|| {
            black_box(
                planner
                    .place(&pick.end, &held, "cube", hang_of("cube"), &bin)
                    .expect("plans"),
            )
        })
    });
    c.bench_function("place motion plan, trajectories timed", |b| {
        b.iter(|| {
            let m = planner
                .place(&pick.end, &held, "cube", hang_of("cube"), &bin)
                .expect("plans");
            black_box(m.duration())
        })
    });
    // The worst pick that succeeds: a cube turned 25° against a tall
    // basket wall (generated G7-0397), every centred grasp refused, then
    // off its centre.
    let mut walled = state.clone();
    walled.objects.truncate(1);
    walled.objects[0].location = proact_protocol::Location::Table;
    walled.objects[0].pose = pose_at([0.562, -0.053, 0.025], 65.0);
    walled.containers[0].min = [0.538 - 0.141, 0.113 - 0.1265, 0.0];
    walled.containers[0].max = [0.538 + 0.141, 0.113 + 0.1265, 0.119];
    c.bench_function("pick off centre beside a basket wall", |b| {
        b.iter(|| black_box(planner.pick(&w.q, &walled, cube).expect("plans")))
    });
    // A place into a basket already holding three objects: the release
    // spot's grid, pickability and room for what may come, at both turns.
    let mut crowded = held.clone();
    for (k, (x, y)) in [(0.38, -0.30), (0.50, -0.30), (0.44, -0.20)]
        .into_iter()
        .enumerate()
    {
        let mut o = state.objects[0].clone();
        o.id = 100 + k as u32;
        o.label = ["cube", "tennis_ball", "mug"][k].into();
        o.location = proact_protocol::Location::Container(bin.id.clone());
        o.pose = pose_at([x, y, 0.04], 30.0 * k as f64);
        crowded.objects.push(o);
    }
    let (lo, hi) = (crowded.containers[0].min, crowded.containers[0].max);
    for o in crowded.objects.iter_mut().filter(|o| o.id >= 100) {
        // Inside the basket wherever S1 has it.
        let (fx, fy) = ((o.pose.p[0] - 0.38) / 0.12, (o.pose.p[1] + 0.30) / 0.10);
        o.pose.p[0] = lo[0] + (hi[0] - lo[0]) * (0.25 + 0.5 * fx);
        o.pose.p[1] = lo[1] + (hi[1] - lo[1]) * (0.3 + 0.4 * fy);
    }
    c.bench_function("place into a basket holding three objects", |b| {
        b.iter(|| {
            black_box(
                planner
                    .place(&pick.end, &crowded, "cube", hang_of("cube"), &bin)
                    .expect("plans"),
            )
        })
    });
    // The same with a mustard bottle in the hand: taller than the rim, so
    // every spot of the first rank casts its lines of sight.
    let mut tall = crowded.clone();
    tall.objects[0].label = "mustard_bottle".into();
    tall.objects[0].pose.p[2] = tcp.z + 0.03 - 0.095;
    let blind = Planner::default();
    for (name, p) in [
        (
            "place a mustard bottle into a basket holding three objects",
            &planner,
        ),
        ("the same, the camera not weighed", &blind),
    ] {
        c.bench_function(name, |b| {
            b.iter(|| {
                black_box(
                    p.place(
                        &pick.end,
                        &tall,
                        "mustard_bottle",
                        hang_of("mustard_bottle"),
                        &bin,
                    )
                    .expect("plans"),
                )
            })
        });
    }
    let scene = Scene::from_state(&state, &[]);
    c.bench_function("collision check of one configuration", |b| {
        b.iter(|| black_box(scene.collision(&w.q, Hand::open())))
    });

    c.bench_function("monitor tick (continuous, 4 objects)", |b| {
        let mut m = Monitor::new(MonitorMode::Continuous);
        m.rebase(&state, &state_goal(&w));
        let goal = state_goal(&w);
        b.iter(|| black_box(m.check(Moment::Tick, &state, &goal)))
    });
}

fn pose_at(p: [f64; 3], yaw_deg: f64) -> proact_protocol::Pose {
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians());
    let q = q.quaternion();
    proact_protocol::Pose {
        p,
        q: [q.i, q.j, q.k, q.w],
    }
}

fn state_goal(w: &World) -> proact_protocol::Goal {
    w.goal.clone()
}

criterion_group!(benches, bench);
criterion_main!(benches);
