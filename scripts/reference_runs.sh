#!/usr/bin/env bash
# Train (or finish) reference runs, two at a time: each line of the list file is
#   CONFIG SEED [EPISODES]
# and trains runs/reference/<config's name>-s<SEED> with --device flex. A run that exists is
# resumed from its newest checkpoint (exactly; see README "Resume"), a finished one skipped,
# so the same command after a crash or a stopped session finishes what is left.
#   scripts/reference_runs.sh runs/reference/uav.list
set -euo pipefail
cd "$(dirname "$0")/.."
list="$1"
jobs="${JOBS:-2}"
bin=target/release/eamarl
[ -x "$bin" ] || cargo build --release
one() {
    local cfg="$1" seed="$2" episodes="${3:-}"
    local name
    name="$(sed -n 's/^name *= *"\(.*\)"/\1/p' "$cfg" | head -1)-s$seed"
    local dir="runs/reference/$name"
    local ep=()
    [ -n "$episodes" ] && ep=(--episodes "$episodes")
    if [ -f "$dir/summary.json" ] && grep -q '"status": "finished"' "$dir/summary.json"; then
        echo "done     $name"
    elif [ -f "$dir/config.toml" ]; then
        echo "resume   $name"
        "$bin" train --resume "$dir" "${ep[@]}" --quiet
    else
        echo "start    $name"
        "$bin" train --config "$cfg" --seed "$seed" --name "$name" --runs runs/reference \
            --device flex "${ep[@]}" --quiet
    fi
}
export -f one
export bin
grep -v '^#' "$list" | grep -v '^\s*$' | xargs -P "$jobs" -L 1 bash -c 'one "$@"' _
