#!/usr/bin/env bash
# Issue 44's grid (configs/experiments/many.toml: spread at N = 3, 6, 15, 30 in PIC's setting,
# rows MADDPG, EA3, PIC, PIC + EA3, 3 seeds each, the default schedule), trained OUTSIDE the
# work tree so that it survives checkouts and sessions, and resumed wherever it stopped.
#
#   scripts/many-grid.sh start     # (re)start: one sweep, two one-thread cells at a time, niced
#   scripts/many-grid.sh start --only many3- --only many6-   # some cells first (sweep's --only)
#   scripts/many-grid.sh status    # every cell: new / running / interrupted / finished
#   scripts/many-grid.sh collect   # copy finished runs (no checkpoints) into runs/reference/many/
#   scripts/many-grid.sh report    # regenerate runs/reference/many/nN-eval.{md,csv,png} per N
#
# EXP=configs/experiments/many_control.toml (the default: many.toml) trains the control (PIC with
# 4 updates per interval, no shuffle) into the same GRID, one sweep at a time.
# GRID (default /work/grid-many) holds a copy of the binary and the configs, the runs
# (GRID/runs) and the sweep's log. `start` first seeds GRID/runs with the finished runs already
# committed under runs/reference/many (a fresh machine skips them); every other cell resumes
# from its newest checkpoint. It needs target/release/eamarl (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
GRID=${GRID:-/work/grid-many}
REF=runs/reference/many
EXP=${EXP:-configs/experiments/many.toml}
case "${1:-}" in
start)
    shift
    [ -x target/release/eamarl ] || { echo "build first: cargo build --release" >&2; exit 1; }
    mkdir -p "$GRID/runs"
    if pgrep -f "sweep .* --runs $GRID/runs" >/dev/null; then
        echo "a sweep of $GRID is running already; see: $0 status" >&2
        exit 1
    fi
    cp target/release/eamarl "$GRID/eamarl.new" && mv "$GRID/eamarl.new" "$GRID/eamarl"
    rm -rf "$GRID/configs" && cp -r configs "$GRID/configs"
    for d in "$REF"/many*; do
        [ -d "$d" ] && [ ! -e "$GRID/runs/$(basename "$d")" ] && cp -r "$d" "$GRID/runs/"
    done
    cd "$GRID"
    nohup nice -n 10 ./eamarl sweep "$EXP" --runs "$GRID/runs" --jobs 2 --quiet "$@" \
        >> sweep.log 2>&1 &
    echo "started; log: $GRID/sweep.log"
    ;;
status)
    (cd "$GRID" && ./eamarl sweep "$EXP" --runs "$GRID/runs" --list)
    for d in "$GRID"/runs/many*; do
        [ -f "$d/metrics.csv" ] && printf '%-24s %s\n' "$(basename "$d")" \
            "$(tail -n 1 "$d/metrics.csv" | cut -d, -f1,3)"
    done
    ;;
collect)
    mkdir -p "$REF"
    for d in "$GRID"/runs/many*; do
        s="$d/summary.json"
        if [ -f "$s" ] && grep -q '"status": "finished"' "$s"; then
            n=$(basename "$d")
            rm -rf "$REF/$n.tmp" && mkdir -p "$REF/$n.tmp"
            cp "$d"/{config.toml,metrics.csv,eval.csv,summary.json,run.json} "$REF/$n.tmp/"
            rm -rf "${REF:?}/$n" && mv "$REF/$n.tmp" "$REF/$n"
            echo "collected $n"
        fi
    done
    ;;
report)
    # the tables and figures tests/it/docs.rs checks, from the collected runs, one per N
    for n in 3 6 15 30; do
        compgen -G "$REF/many$n-*" >/dev/null || continue
        base=$REF/n$n-eval
        rm -f "$base.csv.new"
        target/release/eamarl report --eval "$REF"/many$n-* --baseline "many$n-maddpg" \
            --csv "$base.csv.new" > "$base.md.new"
        mv "$base.csv.new" "$base.csv" && mv "$base.md.new" "$base.md"
        target/release/eamarl plot --eval "$REF"/many$n-* --metric reward --out "$base.png" --force
        echo "wrote $base.{md,csv,png}"
    done
    ;;
*)
    sed -n 2,14p "$0"
    exit 2
    ;;
esac
