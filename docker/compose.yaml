# A site: one Zenoh router, one planner, two simulated robots (r1, r2), all
# clients of the router. From the repository root:
#   docker compose -f docker/compose.yaml up --build
#   proact goal --robot r1 --assign '*=white_basket' --set 'zenoh.connect=["tcp/127.0.0.1:7447"]' \
#       "Put everything in the white_basket."
# Reviewed, not run: the development machines have no Docker engine.
name: proact

services:
  router:
    build:
      context: ..
      dockerfile: docker/router.Dockerfile
    ports:
      - "127.0.0.1:7447:7447"
    restart: unless-stopped

  planner:
    build:
      context: ..
      dockerfile: docker/cloud.Dockerfile
    depends_on: [router]
    volumes:
      - ../config:/etc/proact:ro
    environment:
      # Only read when planner.backend is openai; the builtin needs no key.
      OPENAI_API_KEY: ${OPENAI_API_KEY:-}
    command:
      - --config=/etc/proact/cloud.toml
      - --set=zenoh.mode=client
      - --set=zenoh.connect=["tcp/router:7447"]
      - --set=planner.backend=${PROACT_BACKEND:-builtin}
    restart: unless-stopped

  edge-r1:
    build:
      context: ..
      dockerfile: docker/edge.Dockerfile
    depends_on: [router, planner]
    volumes:
      - ../config:/etc/proact:ro
    command:
      - --config=/etc/proact/edge.toml
      - --robot=r1
      - --set=zenoh.mode=client
      - --set=zenoh.connect=["tcp/router:7447"]
    restart: unless-stopped

  edge-r2:
    build:
      context: ..
      dockerfile: docker/edge.Dockerfile
    depends_on: [router, planner]
    volumes:
      - ../config:/etc/proact:ro
    command:
      - --config=/etc/proact/edge.toml
      - --robot=r2
      - --set=zenoh.mode=client
      - --set=zenoh.connect=["tcp/router:7447"]
      - --set=sim.seed=2
    restart: unless-stopped
