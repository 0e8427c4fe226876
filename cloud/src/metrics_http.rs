//! Prometheus `/metrics` over HTTP (axum), on `planner.metrics_listen`.

use std::net::SocketAddr;
use std::sync::Arc;

use axum::Router;
use axum::extract::State;
use axum::http::header::CONTENT_TYPE;
use axum::response::IntoResponse;
use axum::routing::get;
use proact_protocol::InstanceId;
use tokio::task::JoinHandle;

use crate::metrics::Metrics;

#[derive(Clone)]
struct Ctx {
    metrics: Arc<Metrics>,
    instance: InstanceId,
    backend: &'static str,
}

/// Serves `/metrics` on `addr`; returns the bound address (port 0 picks one).
pub async fn serve(
    addr: SocketAddr,
    metrics: Arc<Metrics>,
    instance: InstanceId,
    backend: &'static str,
) -> std::io::Result<(SocketAddr, JoinHandle<()>)> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    let bound = listener.local_addr()?;
    let app = Router::new()
        .route("/metrics", get(metrics_text))
        .with_state(Ctx {
            metrics,
            instance,
            backend,
        });
    let task = tokio::spawn(async move {
        if let Err(e) = axum::serve(listener, app).await {
            tracing::warn!("metrics server stopped: {e}");
        }
    });
    tracing::info!("metrics on http://{bound}/metrics");
    Ok((bound, task))
}

async fn metrics_text(State(c): State<Ctx>) -> impl IntoResponse {
    (
        [(CONTENT_TYPE, "text/plain; version=0.0.4")],
        c.metrics.prometheus(&c.instance, c.backend),
    )
}
