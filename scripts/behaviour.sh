#!/usr/bin/env bash
# The behaviour check a redesign must pass: every run of scripts/behaviour.list trained for 120
# episodes (warm-up 500 transitions, a metrics row every 20 episodes), and one checksum per run:
# the first 16 hex digits of the MD5 of its metrics.csv without the wall_s column, followed by
# its eval.csv (also without wall_s) when the run evaluates. Same code, same CPU kernels: same checksums.
#
#   scripts/behaviour.sh                       checksums of target/release/eamarl (built if missing)
#   scripts/behaviour.sh --bin PATH            ... of another binary
#   scripts/behaviour.sh --against SUMS        ... and compare them with a file this script wrote
#   scripts/behaviour.sh --against-commit REV  build REV in a worktree under target/behaviour
#                                              (its own target folder: the first time, a full
#                                              burn build), check it, then compare this tree's
#                                              binary with it
#   scripts/behaviour.sh --halfway DIR         train every run to episode 60 only, with a checkpoint
#                                              there, into DIR (a new folder), to resume later (PER
#                                              anneals over 120 episodes, as the whole run does)
#   scripts/behaviour.sh --resume DIR          resume copies of DIR's runs to episode 120 and give
#                                              their checksums: a binary that loads the checkpoints
#                                              another one wrote gives the uninterrupted runs'
#   --jobs N (default 2)  --only LABEL (repeatable)
#
# The checksums depend on the CPU's matrix kernels (AVX2 and AVX-512 machines differ): compare
# two binaries on one machine, never against numbers from another one. Exit status 1 when some
# checksum differs. The runs go to a temporary folder this script makes and removes.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
bin=target/release/eamarl
list=scripts/behaviour.list
jobs=2
against=""
commit=""
only=()
halfway=""
resume=""
while [ $# -gt 0 ]; do
    case "$1" in
        --bin) bin="$2"; shift 2 ;;
        --list) list="$2"; shift 2 ;;
        --jobs) jobs="$2"; shift 2 ;;
        --against) against="$2"; shift 2 ;;
        --against-commit) commit="$2"; shift 2 ;;
        --only) only+=("$2"); shift 2 ;;
        --halfway) halfway="$2"; shift 2 ;;
        --resume) resume=$(realpath "$2"); shift 2 ;;
        *) echo "behaviour.sh: unknown argument $1 (see the comment at the top)" >&2; exit 2 ;;
    esac
done

if [ -n "$commit" ]; then
    rev=$(git rev-parse --short=12 "$commit")
    work="target/behaviour/$rev"
    refbin="target/behaviour/target/release/eamarl"
    sums="target/behaviour/$rev.sums"
    if [ ! -s "$sums" ]; then
        if [ ! -d "$work" ]; then
            mkdir -p target/behaviour
            git worktree add --detach "$work" "$rev" >&2
        fi
        (cd "$work" && CARGO_TARGET_DIR="$root/target/behaviour/target" cargo build --release --quiet) >&2
        args=(--bin "$refbin" --list "$list" --jobs "$jobs")
        for o in "${only[@]}"; do args+=(--only "$o"); done
        "$0" "${args[@]}" > "$sums.tmp"
        mv "$sums.tmp" "$sums"
    fi
    against="$sums"
    echo "reference $rev: $sums" >&2
fi

if [ "$bin" = target/release/eamarl ]; then
    cargo build --release --quiet
fi
bin=$(realpath "$bin")
if [ -n "$halfway" ]; then
    if [ -e "$halfway" ]; then
        echo "behaviour.sh: $halfway exists; --halfway writes a new folder" >&2
        exit 2
    fi
    mkdir -p "$halfway"
    halfway=$(realpath "$halfway")
fi

tmp=$(mktemp -d "${TMPDIR:-/tmp}/eamarl-behaviour.XXXXXX")
trap 'rm -rf "$tmp"' EXIT

# LABEL CONFIG [KEY=VALUE ...] lines, comments and blank lines dropped, --only applied
grep -v '^\s*#' "$list" | grep -v '^\s*$' | while read -r label rest; do
    if [ ${#only[@]} -gt 0 ]; then
        keep=""
        for o in "${only[@]}"; do [ "$o" = "$label" ] && keep=1; done
        [ -n "$keep" ] || continue
    fi
    echo "$label $rest"
done > "$tmp/jobs"

one() {
    local label="$1" config="$2"
    shift 2
    local sets=(--set algo.warmup=500 --set train.log_every=20)
    for kv in "$@"; do sets+=(--set "$kv"); done
    local dir="$tmp/runs/$label"
    if [ -n "$halfway" ]; then
        if "$bin" train --config "$config" --episodes 60 --runs "$halfway" --name "$label" \
            --quiet "${sets[@]}" --set train.save_every=60 --set algo.per.anneal_episodes=120 \
            > "$tmp/$label.log" 2>&1; then
            echo "$label at episode 60"
        else
            echo "$label FAILED: $(tail -1 "$tmp/$label.log")"
        fi
        return 0
    elif [ -n "$resume" ]; then
        mkdir -p "$tmp/runs"
        cp -r "$resume/$label" "$dir"
        if ! "$bin" train --resume "$dir" --episodes 120 --quiet > "$tmp/$label.log" 2>&1; then
            echo "$label FAILED: $(tail -1 "$tmp/$label.log")"
            return 0
        fi
    elif ! "$bin" train --config "$config" --episodes 120 --runs "$tmp/runs" --name "$label" \
        --quiet "${sets[@]}" > "$tmp/$label.log" 2>&1; then
        echo "$label FAILED: $(tail -1 "$tmp/$label.log")"
        return 0
    fi
    local sum
    sum=$({
        cut -d, -f1,2,4- "$dir/metrics.csv"
        [ -f "$dir/eval.csv" ] && cut -d, -f1,2,4- "$dir/eval.csv"
        true
    } | md5sum | cut -c1-16)
    echo "$label $sum"
}
export -f one
export bin tmp halfway resume
# one line per job, split into words by the shell (no quote processing: values keep their quotes)
xargs -P "$jobs" -d '\n' -n 1 bash -c 'one $1' _ < "$tmp/jobs" > "$tmp/out"
# in the list's order
while read -r label _; do grep "^$label " "$tmp/out"; done < "$tmp/jobs" > "$tmp/sums"

if [ -z "$against" ] || [ -n "$halfway" ]; then
    cat "$tmp/sums"
    grep -q FAILED "$tmp/sums" && exit 1
    exit 0
fi
status=0
while read -r label sum; do
    want=$(awk -v l="$label" '$1 == l {print $2}' "$against")
    if [ -z "$want" ]; then
        echo "$label $sum  (not in $against)"
    elif [ "$want" = "$sum" ]; then
        echo "$label $sum  same"
    else
        echo "$label $sum  DIFFERS (was $want)"
        status=1
    fi
done < "$tmp/sums"
exit $status
