# The planner service. Build from the repository root:
#   docker build -f docker/cloud.Dockerfile -t proact-cloud .
#   docker run --rm -e OPENAI_API_KEY -v $PWD/config:/etc/proact:ro proact-cloud \
#       --config /etc/proact/cloud.toml --set zenoh.connect='["tcp/router:7447"]'
# Reviewed, not run: the development machines have no Docker engine.

FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p proact-cloud --bin proact-cloud

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/proact --create-home proact
COPY --from=build /src/target/release/proact-cloud /usr/local/bin/proact-cloud
COPY config /etc/proact
USER proact
WORKDIR /var/lib/proact
# Prometheus /metrics when planner.metrics_listen is set to 0.0.0.0:9464.
EXPOSE 9464
ENTRYPOINT ["/usr/local/bin/proact-cloud"]
CMD ["--config", "/etc/proact/cloud.toml"]
