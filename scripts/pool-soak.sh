#!/usr/bin/env bash
# A planner pool under a fleet, on this host over loopback:
#   `proact router`, three `proact-cloud` processes (the builtin planner with
#   a 1 s think time, 8 calls in flight each: a stand-in for a slow VLM),
#   ROBOTS simulated robots (ground-truth observer) repeating episodes for
#   SECONDS; one instance is SIGKILLed halfway.
#
#   scripts/pool-soak.sh [ROBOTS] [SECONDS] [OUT.json]     (defaults 500 120 pool-soak.json)
#
# PROACT_SOAK_CAP sets each instance's calls in flight (default 8). With 8,
# a few hundred robots saturate the pool (every answer waits in a queue);
# a larger cap leaves the survivors room, which is what a failover figure
# that measures the failover rather than the queue needs.
# PROACT_SOAK_STAGGER (seconds, default 0) starts each robot's first episode
# after a random delay below it (`proact fleet --stagger`): without one, the
# robots that run the same scenario ask at the same instants, in bursts of
# ROBOTS / 7.
#
# Needs the release binaries (cargo build --release). Prints the fleet's
# summary (per-instance shares, request-to-answer p50/p99/max) and writes its
# report to OUT.json; exits with the fleet's status.
set -euo pipefail
robots=${1:-500}
seconds=${2:-120}
out=${3:-pool-soak.json}
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${PROACT_BIN:-$root/target/release}
port=${PROACT_SOAK_PORT:-17447}
cap=${PROACT_SOAK_CAP:-8}
stagger=${PROACT_SOAK_STAGGER:-0}
at="tcp/127.0.0.1:$port"
for b in proact proact-cloud; do
  [[ -x $bin/$b ]] || { echo "pool-soak: $bin/$b is not built (cargo build --release)" >&2; exit 2; }
done
# Hundreds of Zenoh sessions: more file descriptors than the usual 1024.
ulimit -n 65536 2>/dev/null || echo "pool-soak: cannot raise the open-file limit (ulimit -n $(ulimit -n))" >&2
pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT
# The shipped router config (fleet settings).
RUST_LOG=warn "$bin/proact" router --set "zenoh.config_file=$root/config/zenoh/router.json5" \
  --listen "$at" & pids+=($!)
sleep 0.5
for name in pool-a pool-b pool-c; do
  RUST_LOG=warn "$bin/proact-cloud" --config "$root/config/cloud.toml" \
    --set zenoh.mode=client --set "zenoh.connect=[\"$at\"]" \
    --set "planner.instance=$name" --set 'planner.metrics_listen=""' \
    --set planner.builtin.latency_ms=1000 --set "planner.builtin.max_concurrency=$cap" &
  pids+=($!)
done
victim=${pids[3]}
sleep 1
RUST_LOG=warn "$bin/proact" fleet --robots "$robots" --scenarios S1 S2 S3 S4 S5 S6 S7 \
  --observer truth --soak "$seconds" --stagger "$stagger" --planner-at "$at" --out "$out" &
fleet=$!
sleep $((seconds / 2))
echo "pool-soak: SIGKILL pool-c (pid $victim) at $((seconds / 2)) s" >&2
kill -9 "$victim"
status=0
wait "$fleet" || status=$?
exit "$status"
