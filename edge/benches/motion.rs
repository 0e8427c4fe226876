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
use proact_model::{ik, panda};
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
    let here = panda::tcp(&w.q).translation.vector;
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

    let planner = Planner::default();
    let cube = state.objects[0].id;
    c.bench_function("pick motion plan with collision checks", |b| {
        b.iter(|| black_box(planner.pick(&w.q, &state, cube).expect("plans")))
    });
    let pick = planner.pick(&w.q, &state, cube).expect("plans");
    let mut held = state.clone();
    held.gripper.holding = Some(cube);
    held.objects[0].location = proact_protocol::Location::Gripper;
    // Where the pick left it: 3 cm of it between the fingertips.
    let tcp = panda::tcp(&pick.end).translation.vector;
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
    let scene = Scene::from_state(&state, &[]);
    c.bench_function("collision check of one configuration", |b| {
        b.iter(|| black_box(scene.collision(&w.q, Hand::OPEN)))
    });

    c.bench_function("monitor tick (continuous, 4 objects)", |b| {
        let mut m = Monitor::new(MonitorMode::Continuous);
        m.rebase(&state, &state_goal(&w));
        let goal = state_goal(&w);
        b.iter(|| black_box(m.check(Moment::Tick, &state, &goal)))
    });
}

fn state_goal(w: &World) -> proact_protocol::Goal {
    w.goal.clone()
}

criterion_group!(benches, bench);
criterion_main!(benches);
