//! `proact goal --robot ID "instruction"`: send a new instruction to a
//! running robot (the paper's goal-change disturbance).

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{Context, bail};
use proact_protocol::{ContainerId, Goal, KeySpace, RobotId, V1, encode};
use proact_runtime::ZenohSettings;

/// Where `proact goal` looks for the robot when the config names no
/// endpoint: the loopback peer that `proact demo` listens on.
pub const DEFAULT_CONNECT: &str = "tcp/127.0.0.1:7447";

/// A goal from the command line: the text, and `CATEGORY=CONTAINER` pairs.
pub fn build_goal(text: &str, assign: &[String]) -> anyhow::Result<Goal> {
    let assign = if assign.is_empty() {
        None
    } else {
        let mut map = BTreeMap::new();
        for pair in assign {
            let (category, container) = pair.split_once('=').with_context(|| {
                format!("--assign {pair:?}: expected CATEGORY=CONTAINER, e.g. food=white_basket")
            })?;
            let container = ContainerId::new(container.trim())
                .map_err(|e| anyhow::anyhow!("--assign {pair:?}: container {e}"))?;
            map.insert(category.trim().to_owned(), container);
        }
        Some(map)
    };
    let goal = Goal {
        v: V1,
        text: text.to_owned(),
        assign,
    };
    encode(&goal).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(goal)
}

/// Waits until `robot` is alive, then puts `goal` on its goal key.
pub async fn send(
    zenoh: &ZenohSettings,
    keys: &KeySpace,
    robot: &RobotId,
    goal: &Goal,
    wait: Duration,
) -> anyhow::Result<()> {
    let payload = encode(goal).map_err(|e| anyhow::anyhow!("{e}"))?;
    let session = tokio::time::timeout(Duration::from_secs(10), zenoh.open())
        .await
        .context("opening the Zenoh session timed out")?
        .map_err(|e| anyhow::anyhow!("cannot open a Zenoh session: {e}"))?;
    let result = async {
        let alive_key = keys.alive(robot);
        if !robot_alive(&session, &alive_key, wait).await? {
            bail!(
                "robot {robot} is not alive: no liveliness token on {alive_key} within {:.1} s \
                 (is it running, and does zenoh.connect reach it?)",
                wait.as_secs_f64()
            );
        }
        session
            .put(keys.goal(robot), payload)
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .await
            .map_err(|e| anyhow::anyhow!("put on {}: {e}", keys.goal(robot)))?;
        Ok(())
    }
    .await;
    // Closing flushes what was put.
    let _ = session.close().await;
    result
}

/// Asks for the robot's liveliness token until it answers or `wait` passes.
async fn robot_alive(session: &zenoh::Session, key: &str, wait: Duration) -> anyhow::Result<bool> {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        let replies = session
            .liveliness()
            .get(key)
            .timeout(Duration::from_millis(500))
            .await
            .map_err(|e| anyhow::anyhow!("liveliness query on {key}: {e}"))?;
        while let Ok(reply) = replies.recv_async().await {
            if reply.result().is_ok() {
                return Ok(true);
            }
        }
        if tokio::time::Instant::now() >= deadline {
            return Ok(false);
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Send a new instruction to a running robot (a goal change).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The robot to instruct.
    #[arg(long, value_name = "ID")]
    pub robot: String,
    /// Machine-readable form of the goal for the builtin planner and the
    /// success check: CATEGORY=CONTAINER, repeatable; "*" is every other
    /// category (e.g. --assign '*=white_basket').
    #[arg(long, value_name = "CATEGORY=CONTAINER")]
    pub assign: Vec<String>,
    /// Seconds to wait for the robot's liveliness token.
    #[arg(long, default_value_t = 5.0, value_name = "S")]
    pub wait: f64,
    /// The instruction, e.g. "Put everything in the white_basket."
    pub text: String,
}

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let Args {
        robot,
        assign,
        wait,
        text,
    } = args;
    let robot = match RobotId::new(robot.as_str()) {
        Ok(r) => r,
        Err(e) => {
            return crate::fail(
                crate::BAD_INPUT,
                &format!("--robot {robot:?}: robot ID {e}"),
            );
        }
    };
    let goal = match build_goal(&text, &assign) {
        Ok(g) => g,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    if !(wait.is_finite() && wait >= 0.0) {
        return crate::fail(
            crate::BAD_INPUT,
            &format!("--wait {wait}: expected seconds >= 0"),
        );
    }
    let mut zenoh = config.edge.zenoh.clone();
    if zenoh.connect.is_none() && zenoh.config_file.is_none() {
        zenoh.connect = DEFAULT_CONNECT.parse().ok().map(|ep| vec![ep]);
        zenoh.listen = Some(Vec::new());
    }
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(r) => r,
        Err(e) => return crate::fail(1, &format!("cannot start the async runtime: {e}")),
    };
    let keys = config.edge.keys.clone();
    let sent = runtime.block_on(send(
        &zenoh,
        &keys,
        &robot,
        &goal,
        Duration::from_secs_f64(wait),
    ));
    match sent {
        Ok(()) => {
            println!("goal sent to {robot} on {}", keys.goal(&robot));
            std::process::ExitCode::SUCCESS
        }
        Err(e) => crate::fail(1, &e),
    }
}
