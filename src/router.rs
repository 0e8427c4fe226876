//! `proact router`: a Zenoh router for a site, so that a deployment needs no
//! separate zenohd. Edge agents, planner instances and tools connect to it
//! as clients (config/zenoh/client.json5). Everything Zenoh's router does
//! comes from the config: TLS listeners and mutual authentication,
//! `access_control` rules, session limits (config/zenoh/router.json5,
//! docs/deployment.md).

use std::str::FromStr;

use anyhow::Context;
use proact_runtime::{ZenohMode, ZenohSettings};
use zenoh::config::EndPoint;

/// Where a router listens when neither `--listen` nor the config says:
/// loopback on Zenoh's usual port (never every interface by surprise).
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

/// The router's Zenoh settings: the config's `[zenoh]` in router mode,
/// `--listen` replacing its endpoints. A router connects to nothing unless
/// the config says so.
pub fn settings(base: &ZenohSettings, listen: &[String]) -> anyhow::Result<ZenohSettings> {
    let mut z = base.clone();
    z.mode = Some(ZenohMode::Router);
    if !listen.is_empty() {
        let eps = listen
            .iter()
            .map(|s| {
                EndPoint::from_str(s).map_err(|e| {
                    anyhow::anyhow!(
                        "--listen {s:?}: not a Zenoh endpoint like \"tcp/0.0.0.0:7447\": {e}"
                    )
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        z.listen = Some(eps);
    } else if z.listen.is_none() && z.config_file.is_none() {
        z.listen = Some(vec![EndPoint::from_str(DEFAULT_LISTEN).map_err(|e| {
            anyhow::anyhow!("default endpoint {DEFAULT_LISTEN}: {e}")
        })?]);
    }
    if z.connect.is_none() && z.config_file.is_none() {
        z.connect = Some(Vec::new());
    }
    Ok(z)
}

/// Opens the router and serves until SIGINT or SIGTERM.
pub async fn run(zenoh: &ZenohSettings) -> anyhow::Result<()> {
    let config = zenoh
        .to_zenoh_config()
        .map_err(|e| anyhow::anyhow!("Zenoh config: {e}"))?;
    let listen = config
        .get_json("listen/endpoints")
        .unwrap_or_else(|_| "?".into());
    // Signals first: a SIGTERM that arrives while the router starts (or
    // right after it listens) still ends it cleanly.
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
        .context("cannot watch SIGTERM")?;
    let session = zenoh::open(config)
        .await
        .map_err(|e| anyhow::anyhow!("cannot open the router (listen {listen}): {e}"))?;
    let zid = session.info().zid().await;
    #[allow(clippy::print_stdout)]
    {
        println!("proact router {zid} listening on {listen}");
    }
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
    tracing::info!("router {zid} stopping");
    session
        .close()
        .await
        .map_err(|e| anyhow::anyhow!("closing the router: {e}"))?;
    Ok(())
}

/// A Zenoh router for a site: edge agents, planner instances and tools
/// connect to it as clients (instead of a separate zenohd). Runs until
/// SIGINT/SIGTERM. TLS, access control and limits come from the Zenoh
/// json5 file named by zenoh.config_file (e.g. config/zenoh/router.json5).
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Endpoints to listen on (repeatable; default: zenoh.listen from
    /// the config, else tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
}

/// Runs the command; its exit code.
pub fn command(config: &crate::config::ProactConfig, args: Args) -> std::process::ExitCode {
    let Args { listen } = args;
    let zenoh = match settings(&config.edge.zenoh, &listen) {
        Ok(z) => z,
        Err(e) => return crate::fail(crate::BAD_INPUT, &e),
    };
    let runtime = match crate::runtime() {
        Ok(r) => r,
        Err(e) => return crate::fail(1, &e),
    };
    match runtime.block_on(run(&zenoh)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => crate::fail(1, &e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn router_settings_default_to_loopback_and_take_listen() {
        let base = ZenohSettings {
            mode: None,
            listen: None,
            connect: None,
            config_file: None,
            multicast_scouting: None,
            shared_memory: None,
        };
        let z = settings(&base, &[]).expect("defaults");
        assert_eq!(z.mode, Some(ZenohMode::Router));
        let l: Vec<String> = z.listen.iter().flatten().map(ToString::to_string).collect();
        assert_eq!(l, vec![DEFAULT_LISTEN.to_owned()]);
        let z = settings(&base, &["tcp/0.0.0.0:7500".into()]).expect("listen");
        let l: Vec<String> = z.listen.iter().flatten().map(ToString::to_string).collect();
        assert_eq!(l, vec!["tcp/0.0.0.0:7500".to_owned()]);
        let err = settings(&base, &["nonsense".into()]).expect_err("bad endpoint");
        assert!(err.to_string().contains("--listen \"nonsense\""), "{err}");
    }
}
