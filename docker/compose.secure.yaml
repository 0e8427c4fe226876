# The same site with TLS, mutual authentication and access control
# (docs/deployment.md). Make the certificates first, then layer this file
# over compose.yaml:
#   scripts/make-certs.sh docker/tls router planner operator r1 r2
#   chown 10001 docker/tls/*.key     # the containers' user (uid 10001) reads its key
#   docker compose -f docker/compose.yaml -f docker/compose.secure.yaml up --build
# The router certificate is made for the name "router" (the service name the
# clients connect to). Operators connect with operator.crt/.key and
# config/zenoh/client-tls.json5 (docs/deployment.md shows the command).
# Reviewed, not run: the development machines have no Docker engine.

services:
  router:
    volumes:
      - ../config/zenoh/router-secure.json5:/etc/zenoh/router.json5:ro
      - ./tls/ca.crt:/etc/proact-tls/ca.crt:ro
      - ./tls/router.crt:/etc/proact-tls/router.crt:ro
      - ./tls/router.key:/etc/proact-tls/router.key:ro

  planner:
    volumes:
      - ./tls/ca.crt:/etc/proact-tls/ca.crt:ro
      - ./tls/planner.crt:/etc/proact-tls/client.crt:ro
      - ./tls/planner.key:/etc/proact-tls/client.key:ro
    command:
      - --config=/etc/proact/cloud.toml
      - --set=zenoh.config_file="/etc/proact/zenoh/client-tls.json5"
      - --set=zenoh.connect=["tls/router:7447"]
      - --set=planner.backend=${PROACT_BACKEND:-builtin}

  edge-r1:
    volumes:
      - ./tls/ca.crt:/etc/proact-tls/ca.crt:ro
      - ./tls/r1.crt:/etc/proact-tls/client.crt:ro
      - ./tls/r1.key:/etc/proact-tls/client.key:ro
    command:
      - --config=/etc/proact/edge.toml
      - --robot=r1
      - --set=zenoh.config_file="/etc/proact/zenoh/client-tls.json5"
      - --set=zenoh.connect=["tls/router:7447"]

  edge-r2:
    volumes:
      - ./tls/ca.crt:/etc/proact-tls/ca.crt:ro
      - ./tls/r2.crt:/etc/proact-tls/client.crt:ro
      - ./tls/r2.key:/etc/proact-tls/client.key:ro
    command:
      - --config=/etc/proact/edge.toml
      - --robot=r2
      - --set=zenoh.config_file="/etc/proact/zenoh/client-tls.json5"
      - --set=zenoh.connect=["tls/router:7447"]
      - --set=sim.seed=2
