# One edge agent (`proact-edge`): perception, the plan monitor, motion and
# execution next to the robot; the simulated Panda unless the config says
# otherwise. Build from the repository root:
#   docker build -f docker/edge.Dockerfile -t proact-edge .
#   docker run --rm -v $PWD/config:/etc/proact:ro proact-edge \
#       --config /etc/proact/edge.toml --robot r1 --set 'zenoh.connect=["tcp/router:7447"]'
# With perception.segmenter = "onnx", mount ONNX Runtime (libonnxruntime.so,
# 1.31.x) and the model, and set ORT_DYLIB_PATH to the library.
# Reviewed, not run: the development machines have no Docker engine.

FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p proact-edge --bin proact-edge

FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/proact --create-home proact
COPY --from=build /src/target/release/proact-edge /usr/local/bin/proact-edge
COPY config /etc/proact
USER proact
WORKDIR /var/lib/proact
# Runs until stopped (SIGTERM from `docker stop`), taking goals on its goal key.
ENTRYPOINT ["/usr/local/bin/proact-edge"]
CMD ["--config", "/etc/proact/edge.toml"]
