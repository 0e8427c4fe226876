//! `proact perceive --scenario FILE --out DIR [--at-time T]`: the state
//! estimator on the simulated camera; `proact perceive --mcap FILE --out DIR
//! [--at-time T] [--workcell FILE]`: on a rosbag2 MCAP recording of the
//! camera topics (contract §8): every frame up to T seconds into the
//! recording, then `state.json` and the augmented image (no truth).
//!
//! On the simulated camera: Runs the scenario's world (the arm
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
use proact_model::arm;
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
            tcp: arm::tcp(&world.q),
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
    let image = write_augmented(out, &est, &sensor.frame().rgb, &camera, cfg)?;
    Ok(Perceived {
        state,
        truth,
        image,
        frames,
    })
}

/// The estimator's augmented image of `rgb` into `out` (JPEG or PNG per
/// `edge.image_format`); its path.
fn write_augmented(
    out: &Path,
    est: &Estimator<impl proact_edge::perception::segment::Segmenter>,
    rgb: &[u8],
    camera: &proact_model::camera::Camera,
    cfg: &EdgeConfig,
) -> anyhow::Result<PathBuf> {
    let encoding = cfg.edge.image_encoding();
    let name = match encoding {
        Encoding::Jpeg { .. } => "augmented.jpg",
        Encoding::Png => "augmented.png",
    };
    let image = out.join(name);
    let bytes = augment::encode(&est.augmented(rgb), camera.width, camera.height, encoding)
        .context("cannot encode the augmented image")?;
    std::fs::write(&image, bytes).with_context(|| format!("cannot write {}", image.display()))?;
    Ok(image)
}

fn write_json(path: &Path, state: &EnvState) -> anyhow::Result<()> {
    // `encode` validates; the file is the same JSON, indented for people.
    let compact = encode(state).with_context(|| format!("{}: invalid state", path.display()))?;
    let value: serde_json::Value = serde_json::from_slice(&compact)?;
    let mut text = serde_json::to_string_pretty(&value)?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// `perceive`'s arguments: a scenario on the simulated camera, or a
/// recording.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (see docs/scenarios.md).
    #[arg(
        long,
        value_name = "FILE",
        required_unless_present = "mcap",
        conflicts_with = "mcap"
    )]
    pub scenario: Option<PathBuf>,
    /// A rosbag2 MCAP recording of the camera topics of `[ros2]` (the
    /// `.mcap` file, or the bag folder holding one). Also `edge.camera =
    /// "mcap"` with `mcap.file`.
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// With --mcap: the site's fixtures (a workcell or scenario file) for
    /// container locations and the camera pose when the recording has no
    /// /tf_static.
    #[arg(long, value_name = "FILE", requires = "mcap")]
    pub workcell: Option<PathBuf>,
    /// Output folder (created if needed).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seconds to run first: simulated (time-based disturbances fire), or
    /// into the recording.
    #[arg(long, default_value_t = 0.0, value_name = "T")]
    pub at_time: f64,
}

/// What `perceive --mcap` wrote.
#[derive(Debug)]
pub struct FromRecording {
    pub state: EnvState,
    pub image: PathBuf,
    pub frames: u64,
    /// The recording's time of the last frame used, seconds.
    pub at_s: f64,
    pub pose_from_tf: bool,
}

/// The estimator on the recording's frames up to `at_time` seconds into it.
pub fn run_mcap(
    path: &Path,
    workcell: Option<&proact_model::Workcell>,
    out: &Path,
    at_time: f64,
    cfg: &EdgeConfig,
) -> anyhow::Result<FromRecording> {
    use proact_edge::camera::{CameraSource, Capture};
    use proact_edge::ros2::{McapCamera, Pace};
    let file = proact_edge::ros2::mcap_file(path).map_err(|e| anyhow::anyhow!("{e}"))?;
    let fallback = match workcell {
        Some(w) => w.camera.camera(cfg.sim.camera.camera()),
        None => cfg.sim.camera.camera(),
    };
    let clock = proact_edge::runner::SystemClock::default();
    let mut cam = McapCamera::open(&file, &cfg.ros2, fallback, Pace::Fastest, clock)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let (camera, pose_from_tf) = cam.camera().map_err(|e| anyhow::anyhow!("{e}"))?;
    cam.set_camera(camera);
    let containers = workcell.map(|w| w.container_states()).unwrap_or_default();
    let segmenter = cfg
        .perception
        .segmenter(cfg.sim.seed)
        .context("cannot start the segmenter")?;
    let mut est = Estimator::new(
        cfg.perception.estimator_params(),
        segmenter,
        camera,
        containers,
    );
    // The arm is not in the recording's camera topics: perception treats
    // the hand as empty and out of the way.
    let robot = Proprioception {
        tcp: arm::tcp(&arm::ready()),
        grasped: false,
    };
    let mut frames = 0u64;
    let mut at_s = 0.0;
    let mut rgb = Vec::new();
    loop {
        let last = match cam.next() {
            Some(Capture::Frame(f)) => {
                frames += 1;
                at_s = f.stamp_s;
                let last = f.stamp_s + 1e-9 >= at_time;
                if last {
                    est.request_update();
                }
                est.step(&f.view, &robot, f.stamp_s)
                    .context("perception failed")?;
                if last {
                    rgb.clear();
                    rgb.extend_from_slice(f.view.rgb);
                }
                last
            }
            Some(Capture::State(_)) => false,
            None => {
                cam.failed().map_err(|e| anyhow::anyhow!("{e}"))?;
                if cam.ended() {
                    if frames == 0 {
                        anyhow::bail!(
                            "{}: no colour + depth pair on {} and {}{}",
                            file.display(),
                            cfg.ros2.color_topic,
                            cfg.ros2.depth_topic,
                            cam.last_error
                                .as_ref()
                                .map(|e| format!(" (last refused: {e})"))
                                .unwrap_or_default()
                        );
                    }
                    if at_s + 1e-9 < at_time {
                        tracing::warn!(
                            "the recording ends at {at_s:.2} s, before --at-time {at_time}"
                        );
                    }
                    true
                } else {
                    false
                }
            }
        };
        if last {
            break;
        }
    }
    if rgb.is_empty() {
        // The recording ended before --at-time: one more update on the
        // last frame perceived is not possible; the state stands.
        rgb = vec![0; (camera.width * camera.height * 3) as usize];
    }
    let stamp_ms = (at_s * 1e3).round() as u64;
    let state = est.state(&cfg.robot, stamp_ms);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    write_json(&out.join("state.json"), &state)?;
    let image = write_augmented(out, &est, &rgb, &camera, cfg)?;
    Ok(FromRecording {
        state,
        image,
        frames,
        at_s,
        pose_from_tf,
    })
}

fn print_objects(state: &EnvState) {
    for o in &state.objects {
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
}

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let t = args.at_time;
    if !(t.is_finite() && t >= 0.0) {
        return crate::fail(
            crate::BAD_INPUT,
            &format!("--at-time {t}: expected seconds >= 0"),
        );
    }
    let cfg = &config.edge;
    let recording = args.mcap.clone().or_else(|| {
        (cfg.edge.camera == proact_edge::config::CameraKind::Mcap && !cfg.mcap.file.is_empty())
            .then(|| PathBuf::from(&cfg.mcap.file))
    });
    if let Some(path) = recording.filter(|_| args.scenario.is_none()) {
        let workcell = match args
            .workcell
            .as_deref()
            .map(proact_model::Workcell::load)
            .transpose()
        {
            Ok(w) => w,
            Err(e) => return crate::fail(crate::BAD_INPUT, &format!("--workcell {e}")),
        };
        if !path.exists() {
            return crate::fail(
                crate::BAD_INPUT,
                &format!("--mcap {}: no such file", path.display()),
            );
        }
        return match run_mcap(&path, workcell.as_ref(), &args.out, t, cfg) {
            Ok(p) => {
                println!(
                    "{} at t = {:.2} s: perceived {} objects in {} frames (camera pose from {}); \
                     wrote {}/state.json, {}",
                    path.display(),
                    p.at_s,
                    p.state.objects.len(),
                    p.frames,
                    if p.pose_from_tf {
                        "/tf_static"
                    } else {
                        "the workcell"
                    },
                    args.out.display(),
                    p.image
                        .file_name()
                        .map(|n| n.to_string_lossy())
                        .unwrap_or_default()
                );
                print_objects(&p.state);
                std::process::ExitCode::SUCCESS
            }
            Err(e) => crate::fail(crate::BAD_INPUT, &e),
        };
    }
    let Some(path) = args.scenario.clone() else {
        return crate::fail(crate::BAD_INPUT, &"--scenario FILE or --mcap FILE");
    };
    let scenario = match crate::SceneAt::load_path(&path) {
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
            print_objects(&p.state);
            std::process::ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &e),
    }
}
