#!/usr/bin/env bash
# Table 1 at the paper's own protocol (configs/experiments/table1.toml: MADDPG, DDPG, PER-MADDPG,
# EA3; 10 seeds x 80,000 episodes; its 40 runs' wall times summed to 21.8 core-hours here),
# trained OUTSIDE the work tree so that it survives checkouts and sessions, and resumed wherever
# it stopped.
#
#   scripts/protocol-grid.sh start     # (re)start: two one-thread sweeps side by side, niced
#   scripts/protocol-grid.sh status    # every cell: new / running / interrupted / finished
#   scripts/protocol-grid.sh collect   # copy finished runs (no checkpoints) into runs/reference/
#
# GRID (default /work/grid) holds a copy of the binary and the configs, the runs (GRID/spread)
# and the sweeps' logs. `start` first seeds GRID/spread with the finished runs already committed
# under runs/reference/table1-80k (a fresh machine skips them), then runs the EA3 rows in one
# sweep and the three others in a second (their per-seed costs are about equal), each cell
# resuming from its checkpoint when it was stopped. It needs target/release/eamarl
# (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
GRID=${GRID:-/work/grid}
REF=runs/reference/table1-80k
EXP=configs/experiments/table1.toml
case "${1:-}" in
start)
    [ -x target/release/eamarl ] || { echo "build first: cargo build --release" >&2; exit 1; }
    mkdir -p "$GRID/spread"
    if pgrep -f "sweep $EXP --runs $GRID/spread" >/dev/null; then
        echo "a sweep of $GRID is running already; see: $0 status" >&2
        exit 1
    fi
    cp target/release/eamarl "$GRID/eamarl.new" && mv "$GRID/eamarl.new" "$GRID/eamarl"
    rm -rf "$GRID/configs" && cp -r configs "$GRID/configs"
    for d in "$REF"/spread-*; do
        [ -d "$d" ] && [ ! -e "$GRID/spread/$(basename "$d")" ] && cp -r "$d" "$GRID/spread/"
    done
    cd "$GRID"
    nohup nice -n 10 ./eamarl sweep "$EXP" --runs "$GRID/spread" --jobs 1 --quiet --only ea3 \
        >> sweep-ea3.log 2>&1 &
    nohup nice -n 10 ./eamarl sweep "$EXP" --runs "$GRID/spread" --jobs 1 --quiet \
        --only maddpg --only ddpg >> sweep-rest.log 2>&1 &
    echo "started; logs: $GRID/sweep-ea3.log, $GRID/sweep-rest.log"
    ;;
status)
    (cd "$GRID" && ./eamarl sweep "$EXP" --runs "$GRID/spread" --list)
    for d in "$GRID"/spread/spread-*; do
        [ -f "$d/metrics.csv" ] && printf '%-28s %s\n' "$(basename "$d")" \
            "$(tail -n 1 "$d/metrics.csv" | cut -d, -f1,3)"
    done
    ;;
collect)
    mkdir -p "$REF"
    for d in "$GRID"/spread/spread-*; do
        s="$d/summary.json"
        if [ -f "$s" ] && grep -q '"status": "finished"' "$s" && grep -q '"episodes": 80000' "$s"; then
            n=$(basename "$d")
            rm -rf "$REF/$n.tmp" && mkdir -p "$REF/$n.tmp"
            cp "$d"/{config.toml,metrics.csv,summary.json,run.json} "$REF/$n.tmp/"
            rm -rf "${REF:?}/$n" && mv "$REF/$n.tmp" "$REF/$n"
            echo "collected $n"
        fi
    done
    ;;
*)
    sed -n 2,16p "$0"
    exit 2
    ;;
esac
