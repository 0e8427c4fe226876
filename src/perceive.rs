//! `proact perceive --scenario FILE --out DIR [--at-time T]`: the state
//! estimator on the simulated camera. Runs the scenario's world (the arm
//! at rest; time-triggered disturbances fire) with perception on every
//! tick up to T, then one environment update, and writes `state.json` (the
//! perceived `EnvState`), `augmented.jpg` or `.png` (per
//! `edge.image_format`) and `truth.json` (the simulator's ground truth,
//! same schema; its IDs are the simulator's, perception assigns its own).

use std::path::{Path, PathBuf};

use anyhow::Context;
use proact_edge::EdgeConfig;
use proact_edge::perception::augment::{self, Encoding};
use proact_edge::perception::estimator::{Estimator, Proprioception};
use proact_edge::sim::camera::SimCamera;
use proact_model::panda;
use proact_protocol::{EnvState, encode};
use proact_sim::scenario::Scenario;
use proact_sim::world::World;

/// What `perceive` wrote.
#[derive(Debug)]
pub struct Perceived {
    pub state: EnvState,
    pub truth: EnvState,
    pub image: PathBuf,
    pub frames: u64,
}

pub fn run(
    scenario: &Scenario,
    out: &Path,
    at_time: f64,
    cfg: &EdgeConfig,
) -> anyhow::Result<Perceived> {
    let sim = &cfg.sim;
    let mut world = World::new(scenario, sim.tick_hz);
    let camera = sim.camera.camera();
    let mut sensor = SimCamera::new(camera, sim.depth_noise_m, sim.seed);
    let containers = world.truth(&cfg.robot, 0).containers;
    let segmenter = cfg
        .perception
        .segmenter(sim.seed)
        .context("cannot start the segmenter")?;
    let mut est = Estimator::new(
        cfg.perception.estimator_params(),
        segmenter,
        camera,
        containers,
    );
    let mut frames = 0u64;
    loop {
        sensor.capture(&world);
        let robot = Proprioception {
            tcp: panda::tcp(&world.q),
            grasped: world.held().is_some(),
        };
        est.step(&sensor.view(), &robot, world.time)
            .context("perception failed")?;
        frames += 1;
        if world.time + 1e-9 >= at_time {
            // One environment update on the final frame, so that anything
            // that appeared since the last one is in the state.
            est.request_update();
            est.step(&sensor.view(), &robot, world.time)
                .context("perception failed")?;
            break;
        }
        world.tick();
    }
    let stamp_ms = (world.time * 1e3).round() as u64;
    let state = est.state(&cfg.robot, stamp_ms);
    let truth = world.truth(&cfg.robot, state.seq);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_json(&out.join("state.json"), &state)?;
    write_json(&out.join("truth.json"), &truth)?;
    let encoding = cfg.edge.image_encoding();
    let name = match encoding {
        Encoding::Jpeg { .. } => "augmented.jpg",
        Encoding::Png => "augmented.png",
    };
    let rgb = est.augmented(&sensor.frame().rgb);
    let bytes = augment::encode(&rgb, camera.width, camera.height, encoding)
        .context("cannot encode the augmented image")?;
    let image = out.join(name);
    std::fs::write(&image, bytes).with_context(|| format!("cannot write {}", image.display()))?;
    Ok(Perceived {
        state,
        truth,
        image,
        frames,
    })
}

fn write_json(path: &Path, state: &EnvState) -> anyhow::Result<()> {
    // `encode` validates; the file is the same JSON, indented for people.
    let compact = encode(state).with_context(|| format!("{}: invalid state", path.display()))?;
    let value: serde_json::Value = serde_json::from_slice(&compact)?;
    let mut text = serde_json::to_string_pretty(&value)?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// `--scenario FILE --out DIR [--at-time T]`, shared with the other
/// simulated-camera command.
pub type Args = crate::SceneAt;

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let scenario = match args.load() {
        Ok(s) => s,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let Args { out, at_time, .. } = args;
    match run(&scenario, &out, at_time, &config.edge) {
        Ok(p) => {
            println!(
                "{} at t = {at_time} s: perceived {} objects (truth {}) in {} frames; wrote {}/state.json, truth.json, {}",
                scenario.name,
                p.state.objects.len(),
                p.truth.objects.len(),
                p.frames,
                out.display(),
                p.image
                    .file_name()
                    .map(|n| n.to_string_lossy())
                    .unwrap_or_default()
            );
            for o in &p.state.objects {
                println!(
                    "  {:>3} {:<15} {:<13} at [{:.3}, {:.3}, {:.3}]  confidence {:.2}",
                    o.id,
                    o.label,
                    o.location.as_str(),
                    o.pose.p[0],
                    o.pose.p[1],
                    o.pose.p[2],
                    o.confidence
                );
            }
            std::process::ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &e),
    }
}
