//! `proact-edge --config FILE [--robot ID] [--scenario FILE | --workcell FILE] [--once]`:
//! one edge agent against the planner over Zenoh.
#![allow(clippy::print_stdout)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use clap::Parser;
use proact_edge::EdgeConfig;
use proact_edge::journal::Journal;
use proact_edge::link::ZenohLink;
use proact_model::Workcell;
use proact_runtime::ConfigArgs;

/// ProAct edge agent: state estimation, plan monitor, motion and execution
/// next to one robot.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    config: ConfigArgs,

    /// Robot ID (overrides edge.robot).
    #[arg(long, value_name = "ID")]
    robot: Option<String>,

    /// Run this one scenario episode on the simulator, print its summary and
    /// exit (0 goal reached, 1 not).
    #[arg(long, value_name = "FILE", conflicts_with = "workcell")]
    scenario: Option<PathBuf>,

    /// The site's fixtures (containers, camera, table): a workcell file or
    /// a scenario file used as one. With the sim driver, that cell is
    /// simulated with an empty table, waiting for goals on the goal key.
    #[arg(long, value_name = "FILE")]
    workcell: Option<PathBuf>,

    /// Exit after the first episode (0 goal reached, 1 not).
    #[arg(long)]
    once: bool,

    /// Append every event to this JSON Lines file as it happens (the
    /// robot's local record, whatever the network does).
    #[arg(long, value_name = "FILE.jsonl")]
    journal: Option<PathBuf>,

    /// Validate the configuration, print it with defaults filled in, exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    proact_runtime::logging::init("info");
    let cli = Cli::parse();
    let mut sets = cli.config.set.clone();
    if let Some(robot) = &cli.robot {
        sets.push(format!("edge.robot={robot:?}"));
    }
    let args = ConfigArgs {
        config: cli.config.config.clone(),
        set: sets,
    };
    let config = match args.load().and_then(|doc| EdgeConfig::load(&doc)) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("proact-edge: {e}");
            return ExitCode::from(2);
        }
    };
    let workcell = match cli.workcell.as_deref().map(Workcell::load).transpose() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("proact-edge: --workcell {e}");
            return ExitCode::from(2);
        }
    };
    if cli.check_config {
        println!("{config:#?}");
        if let Some(w) = &workcell {
            println!("{w:#?}");
        }
        return ExitCode::SUCCESS;
    }
    match run(&config, &cli, workcell) {
        Ok(Some(true)) => ExitCode::SUCCESS,
        Ok(Some(false)) => ExitCode::from(1),
        Ok(None) => ExitCode::SUCCESS,
        Err(Failure::Input(e)) => {
            eprintln!("proact-edge: {e:#}");
            ExitCode::from(2)
        }
        Err(Failure::Run(e)) => {
            eprintln!("proact-edge: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Why a run did not happen or broke off.
enum Failure {
    /// Bad input: exit 2.
    Input(anyhow::Error),
    /// The run itself failed: exit 1.
    Run(anyhow::Error),
}

/// Opens the Zenoh session and the link, runs the agent on the configured
/// driver and camera, closes everything in order. `Some(success)` after one
/// episode, `None` when stopped by a signal.
fn run(
    config: &EdgeConfig,
    cli: &Cli,
    workcell: Option<Workcell>,
) -> Result<Option<bool>, Failure> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| Failure::Run(e.into()))?;
    // Bad input is refused before the session opens (which may wait for
    // a router).
    let replay = config.edge.camera == proact_edge::config::CameraKind::Mcap;
    let planned = match config.edge.driver {
        _ if replay => Planned::Replay(workcell),
        proact_edge::config::DriverKind::Sim => Planned::Sim(cell(config, cli, workcell)?),
        proact_edge::config::DriverKind::Ros2 => match workcell {
            Some(w) => Planned::Ros2(w),
            None => {
                return Err(Failure::Input(anyhow::anyhow!(
                    "edge.driver = \"ros2\" needs --workcell FILE: the containers, and the \
                     camera pose unless /tf_static publishes it"
                )));
            }
        },
    };
    let session = rt
        .block_on(config.zenoh.open())
        .map_err(|e| Failure::Run(anyhow::anyhow!("cannot open the Zenoh session: {e}")))?;
    let mut cell = match planned {
        Planned::Sim(c) => c,
        Planned::Ros2(w) => ros2_cell(config, w, &session)?,
        Planned::Replay(w) => replay_cell(config, w)?,
    };
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    rt.spawn(async move {
        let mut term =
            match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
                Ok(t) => t,
                Err(_) => return,
            };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
        flag.store(true, Ordering::SeqCst);
    });
    let link = ZenohLink::spawn(
        rt.handle(),
        session.clone(),
        config.keys.clone(),
        config.robot.clone(),
        config.edge.channel_capacity,
    );
    let mut link = match &cli.journal {
        Some(path) => Journal::create(link, path)
            .map_err(|e| Failure::Input(anyhow::anyhow!("--journal {}: {e}", path.display())))?,
        None => Journal::none(link),
    };
    let once = cli.once || cli.scenario.is_some();
    let pacing = if replay {
        match config.mcap.pace {
            proact_edge::ros2::Pace::Recorded => proact_edge::runner::Pacing::Realtime,
            proact_edge::ros2::Pace::Fastest => proact_edge::runner::Pacing::Fastest,
        }
    } else if config.sim.realtime || config.edge.driver != proact_edge::config::DriverKind::Sim {
        proact_edge::runner::Pacing::Realtime
    } else {
        proact_edge::runner::Pacing::Simulated
    };
    let until = if once {
        proact_edge::runner::Until::EpisodeEndOr(stop.clone())
    } else {
        proact_edge::runner::Until::Stopped(stop.clone())
    };
    tracing::info!(
        "robot {} on {} ({} mode)",
        config.robot,
        cell.agent().workcell().name,
        config.edge.monitor
    );
    proact_edge::runner::run(cell.as_mut(), &mut link, pacing, &until, |_, _| {});
    let o = cell.outcome();
    println!(
        "{}: {} — actions {}, replans {}, planner calls {}, wasted {}, {:.1} s; link drops {}",
        cell.agent().workcell().name,
        if o.success {
            "goal reached"
        } else if o.plan_completed {
            "plan completed (the goal assigns no containers: cannot be checked)"
        } else {
            "goal not reached"
        },
        o.steps,
        o.replans,
        o.planner_calls,
        o.wasted_actions,
        o.time_s,
        link.inner().stats.dropped_out.load(Ordering::Relaxed)
    );
    // Let the last publications go out, then stop the link before the
    // session closes.
    std::thread::sleep(Duration::from_millis(50));
    link.into_inner().stop();
    rt.block_on(async {
        let _ = session.close().await;
    });
    // A replayed recording is not an episode; stopped by a signal while
    // running until stopped: a clean exit.
    Ok((once && !replay).then_some(o.success))
}

/// What the configured driver and camera run on.
type EdgeCell = Box<dyn proact_edge::Cell>;

/// The cell as far as it can be made before the Zenoh session opens.
enum Planned {
    Sim(EdgeCell),
    /// A ROS 2 cell needs the session; its workcell is checked.
    Ros2(Workcell),
    /// A recording replayed (`edge.camera = "mcap"`), the fixtures of the
    /// workcell if one was given.
    Replay(Option<Workcell>),
}

/// The agent on a replayed rosbag2 MCAP recording: perception, the monitor
/// and the publications run on its frames; there is no arm (the agent
/// holds when it has a goal). Ends when the recording does.
fn replay_cell(config: &EdgeConfig, workcell: Option<Workcell>) -> Result<EdgeCell, Failure> {
    use proact_edge::ros2::{McapCamera, NoArm};
    use proact_edge::runner::SystemClock;
    let path = std::path::Path::new(&config.mcap.file);
    let workcell = workcell.unwrap_or_else(|| Workcell::new("recording", Vec::new()));
    let clock = SystemClock::default();
    let fallback = workcell.camera.camera(config.sim.camera.camera());
    let mut camera = McapCamera::open(path, &config.ros2, fallback, config.mcap.pace, clock)
        .map_err(|e| Failure::Input(anyhow::anyhow!("mcap.file {e}")))?;
    let (cam, from_tf) = camera
        .camera()
        .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    tracing::info!(
        "replaying {} ({:?} pace): camera {}×{}, pose from {}; edge.driver is not used",
        path.display(),
        config.mcap.pace,
        cam.width,
        cam.height,
        pose_source(from_tf)
    );
    camera.set_camera(cam);
    hardware_cell(
        config,
        workcell,
        cam,
        Box::new(NoArm::new(path)),
        Box::new(camera),
        clock,
    )
}

/// The simulated cell (`edge.driver = "sim"`): the scenario, or the
/// workcell with an empty table, or S7.
#[cfg(feature = "sim")]
fn cell(config: &EdgeConfig, cli: &Cli, workcell: Option<Workcell>) -> Result<EdgeCell, Failure> {
    use proact_sim::scenario::Scenario;
    let scenario = match (&cli.scenario, workcell) {
        (Some(path), _) => Scenario::load(path).map_err(|e| Failure::Input(e.into()))?,
        (None, Some(w)) => empty_cell(&w),
        (None, None) => proact_sim::builtin("S7").map_err(|e| Failure::Run(e.into()))?,
    };
    let segmenter = config
        .perception
        .segmenter(config.sim.seed)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    let agent = proact_edge::AgentConfig::from_edge(config);
    proact_edge::sim::warn_hidden(&scenario, &agent.camera);
    Ok(Box::new(proact_edge::sim::SimRig::new(
        agent,
        proact_edge::sim::RigConfig::from_edge(config),
        &scenario,
        segmenter,
    )))
}

/// The cell `edge.driver = "sim"` names: this build has no simulator.
#[cfg(not(feature = "sim"))]
fn cell(
    _config: &EdgeConfig,
    _cli: &Cli,
    _workcell: Option<Workcell>,
) -> Result<EdgeCell, Failure> {
    Err(Failure::Input(anyhow::anyhow!(
        "edge.driver = \"sim\": this proact-edge was built without the simulator (feature `sim`); \
         use edge.driver = \"ros2\""
    )))
}

/// The agent on a franka_ros2-style robot and a RealSense-style camera on
/// the ROS 2 graph: waits (up to `ros2.startup_timeout_s`) for CameraInfo
/// and a joint state, takes the camera from CameraInfo and `/tf_static`
/// (else the workcell's pose), then builds the agent.
fn ros2_cell(
    config: &EdgeConfig,
    workcell: Workcell,
    session: &zenoh::Session,
) -> Result<EdgeCell, Failure> {
    use proact_edge::driver::RobotDriver;
    use proact_edge::ros2::{Ros2Camera, Ros2Driver};
    use proact_edge::runner::{Clock, SystemClock};
    let r = &config.ros2;
    let node = proact_ros2::node::Node::new(session, r.node(&r.node_name))
        .map_err(|e| Failure::Run(anyhow::anyhow!("ROS 2 node: {e}")))?;
    let clock = SystemClock::default();
    let configured = workcell.camera.camera(config.sim.camera.camera());
    let mut camera = Ros2Camera::new(&node, r, configured, clock)
        .map_err(|e| Failure::Run(anyhow::anyhow!("camera topics: {e}")))?;
    let driver = Ros2Driver::new(&node, r, clock)
        .map_err(|e| Failure::Run(anyhow::anyhow!("robot interfaces: {e}")))?;
    let t0 = clock.now();
    let mut told = 0.0;
    let cam = loop {
        let ready = camera.camera();
        let joints = driver.joint_state();
        if let (Some(c), Ok(_)) = (&ready, &joints) {
            break *c;
        }
        let waited = clock.now() - t0;
        if waited > r.startup_timeout_s {
            let why = match (ready, joints) {
                (None, _) => format!("no CameraInfo on {}", r.camera_info_topic),
                (_, Err(e)) => e.to_string(),
                _ => "?".into(),
            };
            return Err(Failure::Run(anyhow::anyhow!(
                "the robot is not on the ROS 2 graph (domain {}): {why} within {:.0} s",
                r.domain_id,
                r.startup_timeout_s
            )));
        }
        if waited - told >= 5.0 {
            told = waited;
            tracing::info!(
                "waiting for CameraInfo on {} and joint states on {} ({waited:.0} s)",
                r.camera_info_topic,
                r.joint_states_topic
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let (cam, from_tf) = cam;
    tracing::info!(
        "camera {}×{} fx {:.1}, pose from {}",
        cam.width,
        cam.height,
        cam.fx,
        pose_source(from_tf)
    );
    camera.set_camera(cam);
    hardware_cell(
        config,
        workcell,
        cam,
        Box::new(driver),
        Box::new(camera),
        clock,
    )
}

/// Where the camera pose came from, for the log.
fn pose_source(from_tf: bool) -> &'static str {
    if from_tf {
        "/tf_static"
    } else {
        "the workcell"
    }
}

/// The agent on `workcell` with the camera `cam` the graph or the
/// recording described (intrinsics and pose written into the workcell),
/// on these ports.
fn hardware_cell(
    config: &EdgeConfig,
    mut workcell: Workcell,
    cam: proact_model::camera::Camera,
    driver: Box<dyn proact_edge::driver::RobotDriver + Send>,
    camera: Box<dyn proact_edge::camera::CameraSource + Send>,
    clock: proact_edge::runner::SystemClock,
) -> Result<EdgeCell, Failure> {
    workcell.camera.intrinsics = Some((cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy));
    workcell.camera.base_from_camera = Some(cam.base_from_camera);
    let segmenter = config
        .perception
        .segmenter(config.sim.seed)
        .map_err(|e| Failure::Input(anyhow::anyhow!("{e}")))?;
    let agent = proact_edge::Agent::new(
        proact_edge::AgentConfig::from_edge(config),
        &workcell,
        segmenter,
    );
    Ok(Box::new(proact_edge::runner::HardwareCell {
        agent,
        driver,
        camera,
        clock: Box::new(clock),
    }))
}

/// A simulated cell of the workcell's fixtures with nothing on the table.
#[cfg(feature = "sim")]
fn empty_cell(w: &Workcell) -> proact_sim::scenario::Scenario {
    proact_sim::scenario::Scenario {
        name: w.name.clone(),
        description: format!("the work cell {w}"),
        // Nothing to sort yet: the first episode is done at once; goals
        // then come on the goal key.
        goal: proact_protocol::Goal {
            v: proact_protocol::V1,
            text: "Nothing to do until an instruction arrives.".into(),
            assign: Some(Default::default()),
        },
        containers: w.containers.clone(),
        objects: Vec::new(),
        disturbances: Vec::new(),
        libraries: Vec::new(),
    }
}
