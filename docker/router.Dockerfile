# The site's Zenoh router (zenohd 1.10.2, the Zenoh version ProAct is built
# against). Build from the repository root:
#   docker build -f docker/router.Dockerfile -t proact-router .
#   docker run --rm -p 7447:7447 proact-router
# Reviewed, not run: the development machines have no Docker engine.

FROM rust:1.89-bookworm AS build
RUN cargo install zenohd --version 1.10.2 --locked --root /opt/zenoh

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /var/lib/zenoh --create-home zenoh
COPY --from=build /opt/zenoh/bin/zenohd /usr/local/bin/zenohd
COPY config/zenoh/router.json5 /etc/zenoh/router.json5
USER zenoh
WORKDIR /var/lib/zenoh
EXPOSE 7447
ENTRYPOINT ["/usr/local/bin/zenohd"]
CMD ["--config", "/etc/zenoh/router.json5"]
