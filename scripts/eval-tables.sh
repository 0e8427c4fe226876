#!/usr/bin/env bash
# Re-measures the evaluation tables of docs/evaluation.md with one command
# and writes them, with the commit, build and machine they were measured on,
# to docs/eval/ (tables.md, and each run's contract §5/§10 JSON beside it).
#
#   scripts/eval-tables.sh            # release build (what the docs quote)
#   scripts/eval-tables.sh --debug    # the debug build (same simulated
#                                     # results, slower wall times)
#   scripts/eval-tables.sh --sweeps   # also the 100-scenario generated
#                                     # sweeps of seeds 1 and 2 (minutes)
#   OUT=/tmp/tables scripts/eval-tables.sh   # somewhere else
#
# Every number but the wall times is simulated and seeded: the same commit
# gives the same tables on any machine.
set -euo pipefail
cd "$(dirname "$0")/.."

profile=release
sweeps=0
for arg in "$@"; do
    case "$arg" in
        --debug) profile=debug ;;
        --release) profile=release ;;
        --sweeps) sweeps=1 ;;
        *) echo "usage: scripts/eval-tables.sh [--debug|--release] [--sweeps]" >&2; exit 2 ;;
    esac
done
out="${OUT:-docs/eval}"
mkdir -p "$out"

if [ "$profile" = release ]; then
    cargo build --release --locked --bin proact >&2
else
    cargo build --locked --bin proact >&2
fi
proact="target/$profile/proact"

commit="$(git rev-parse --short HEAD)"
if [ -n "$(git status --porcelain --untracked-files=no)" ]; then
    commit="$commit (with uncommitted changes)"
fi
cpu="$(grep -m1 'model name' /proc/cpuinfo 2>/dev/null | cut -d: -f2- | sed 's/^ *//' || true)"
mem="$(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo 2>/dev/null || true)"
md="$out/tables.md"
{
    echo "# Evaluation tables (generated)"
    echo
    echo "Written by \`scripts/eval-tables.sh\`; do not edit by hand. Commit $commit,"
    echo "$profile build, $(date -u +%Y-%m-%d), $(nproc) cores${cpu:+ ($cpu)}${mem:+, $mem},"
    echo "$(rustc --version). Default config: builtin planner, noiseless \`sim\`"
    echo "segmenter, camera at 15 fps. Every number but wall times is simulated and"
    echo "seeded. The method and what the numbers mean: docs/evaluation.md."
    echo
} >"$md"

# run TITLE NAME ARGS...: one `proact eval`, its Markdown table under TITLE,
# its JSON as NAME.json. Exit 1 (some trial could not run) is reported, not
# fatal: the table says so.
run() {
    local title="$1" name="$2"
    shift 2
    local started=$SECONDS
    local code=0
    "$proact" eval "$@" --quiet --out "$out/$name.json" --markdown "$out/$name.md.part" \
        >/dev/null 2>"$out/$name.log" || code=$?
    if [ "$code" -gt 1 ]; then
        echo "error: $title: proact eval exited $code (see $out/$name.log)" >&2
        exit "$code"
    fi
    {
        echo "## $title"
        echo
        echo '```sh'
        if [ -n "${shown_prefix:-}" ]; then echo "$shown_prefix"; fi
        echo "proact eval $(echo "$*" | sed "s|${gen:-/nonexistent}/[0-9]*|gen/|g")"
        echo '```'
        echo
        cat "$out/$name.md.part"
        echo
        echo "$((SECONDS - started)) s wall.$([ "$code" = 1 ] && echo ' Some trials could not run: see the JSON errors.')"
        echo
    } >>"$md"
    rm -f "$out/$name.md.part" "$out/$name.log"
    echo "  $title: $((SECONDS - started)) s" >&2
}

s=config/scenarios
run "Episode level, monitor modes (the pre-failure claim)" monitors \
    --scenarios "$s" --monitor continuous,pre-action,post-execution,on-failure,continuous+relevance --trials 10
run "Plan level, prompting strategies (one shot)" strategies \
    --scenarios "$s" --level plan --strategy proact,llm3-image,owg,vila --trials 10
run "Noisy perception (every error model on)" noisy \
    --scenarios "$s" --trials 10 \
    --set perception.sim.miss_rate=0.1 --set perception.sim.confusion_rate=0.05 \
    --set perception.sim.mask_jitter_px=2 --set sim.depth_noise_m=0.001
run "A flawed planner, 30 % mixed faults, plan level one shot" flawed-plan \
    --scenarios "$s" --level plan --backend flawed --set planner.flawed.rate=0.3 --trials 10
run "A flawed planner, 30 % mixed faults, plan level with two re-asks" flawed-plan-reask \
    --scenarios "$s" --level plan --backend flawed --set planner.flawed.rate=0.3 --reask 2 --trials 10
run "A flawed planner, 30 % mixed faults, episode level" flawed-episode \
    --scenarios "$s" --backend flawed --set planner.flawed.rate=0.3 \
    --monitor continuous,post-execution --trials 10
for kind in hallucinated_id wrong_container missing_object prose truncated ignores_disturbance; do
    run "A flawed planner, 50 % \`$kind\`, episode level" "flawed-$kind" \
        --scenarios "$s" --backend flawed --set planner.flawed.rate=0.5 \
        --set "planner.flawed.kinds=[\"$kind\"]" --monitor continuous,post-execution --trials 5
done

gen="$(mktemp -d)"
trap 'rm -rf "$gen"' EXIT
seeds="3:30"
[ "$sweeps" = 1 ] && seeds="3:30 1:100 2:100"
for pair in $seeds; do
    seed="${pair%%:*}"
    n="${pair##*:}"
    "$proact" scenarios --generate "$n" --seed "$seed" --out "$gen/$seed" >/dev/null
    shown_prefix="proact scenarios --generate $n --seed $seed --out gen/"
    run "Generated scenarios, seed $seed ($n; \`proact scenarios --generate $n --seed $seed\`)" \
        "generated-$seed" --scenarios "$gen/$seed" --level episode --trials 1
    shown_prefix=""
done
echo "wrote $md" >&2
