#!/usr/bin/env bash
# Check a GPU device end to end: build eamarl with its cargo feature, then train, evaluate,
# resume and bench on it, and move checkpoints between it and the flex CPU device.
#
#   scripts/gpu-check.sh wgpu     # Vulkan/Metal/DX12; on a CPU-only Debian machine this
#                                 # installs Mesa's lavapipe (a real, slow, software Vulkan)
#   scripts/gpu-check.sh cuda     # NVIDIA; without a driver only the build and the clean
#                                 # error of --device cuda are checked; without github.com
#                                 # (see below) only a type-check of the feature
#
# Environment: FEATURES (default: the device's feature) and CARGO_TARGET_DIR (default:
# target/<device>, so the default build's binary is left alone); EAMARL=path skips the build.
# Exit 0 when every check passed, 1 otherwise.
set -uo pipefail
cd "$(dirname "$0")/.."
dev="${1:-}"
case "$dev" in
wgpu | cuda) ;;
*)
    echo "usage: scripts/gpu-check.sh wgpu|cuda" >&2
    exit 2
    ;;
esac
features="${FEATURES:-$dev}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target/$dev}"
fails=0
pass() { echo "PASS  $*"; }
fail() {
    echo "FAIL  $*"
    fails=$((fails + 1))
}

if [ "$dev" = wgpu ] && command -v apt-get >/dev/null &&
    ! { dpkg -s mesa-vulkan-drivers && dpkg -s libvulkan1; } >/dev/null 2>&1; then
    echo "installing Mesa's Vulkan drivers (lavapipe) and the Vulkan loader"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null 2>&1 ||
        { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null 2>&1; } ||
        echo "note: could not install mesa-vulkan-drivers libvulkan1; using what is there"
fi

# burn 0.22's CUDA backend links LLVM 23.1, which tracel-llvm-bundler downloads from github.com
# at build time into $XDG_DATA_HOME/tracel. Where GitHub cannot be reached and no bundle is
# installed, the build cannot link: type-check the feature instead (`cargo check`, which needs
# LLVM's headers and llvm-config only), with Debian's newest LLVM standing in for the bundle
# inside $CARGO_TARGET_DIR, and report the build as not done.
bundle="${XDG_DATA_HOME:-$HOME/.local/share}/tracel/tracel-llvm-23.1.0-4"
if [ "$dev" = cuda ] && [ -z "${EAMARL:-}" ] && [ ! -e "$bundle/.tracel-llvm-installed" ] &&
    command -v curl >/dev/null && ! curl -sSfI --max-time 15 https://github.com >/dev/null 2>&1; then
    echo "github.com is unreachable and no LLVM bundle is installed in $bundle:"
    echo "--features cuda cannot link here; type-checking it against Debian's LLVM instead"
    llvm=$(apt-cache search --names-only '^llvm-[0-9]+-dev$' 2>/dev/null | cut -d' ' -f1 | sort -V | tail -1)
    [ -n "$llvm" ] && ! dpkg -s "$llvm" >/dev/null 2>&1 &&
        DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$llvm" >/dev/null 2>&1
    config=$(ls -d /usr/lib/llvm-*/bin/llvm-config 2>/dev/null | sort -V | tail -1)
    if [ -z "$config" ]; then
        fail "no llvm-config found (apt-get install llvm-N-dev), so not even a type-check"
        exit 1
    fi
    standin="$CARGO_TARGET_DIR/llvm-standin"
    mkdir -p "$standin/tracel/tracel-llvm-23.1.0-4/bin"
    ln -sf "$config" "$standin/tracel/tracel-llvm-23.1.0-4/bin/llvm-config"
    touch "$standin/tracel/tracel-llvm-23.1.0-4/.tracel-llvm-installed"
    start=$(date +%s)
    if XDG_DATA_HOME="$(realpath "$standin")" cargo check --release --features "$features"; then
        pass "cargo check --release --features $features, LLVM $("$config" --version) for the bundle ($(($(date +%s) - start)) s)"
    else
        fail "cargo check --release --features $features"
    fi
    fail "cargo build --release --features $features: not possible without the LLVM 23.1 bundle from github.com"
    exit 1
fi

if [ -z "${EAMARL:-}" ]; then
    start=$(date +%s)
    if cargo build --release --features "$features"; then
        pass "cargo build --release --features $features ($(($(date +%s) - start)) s)"
    else
        fail "cargo build --release --features $features"
        exit 1
    fi
    EAMARL="$CARGO_TARGET_DIR/release/eamarl"
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Can the device be opened here? Its error must be one line with exit 2, never a panic.
"$EAMARL" train --config configs/smoke.toml --device "$dev" --episodes 1 --runs "$work/probe" \
    --quiet >"$work/probe.out" 2>"$work/probe.err"
rc=$?
if [ $rc -ne 0 ]; then
    if [ $rc -eq 2 ] && [ "$(wc -l <"$work/probe.err")" -eq 1 ] && ! grep -q panicked "$work/probe.err"; then
        pass "no $dev device here, a clean error: $(cat "$work/probe.err")"
        echo "nothing more can be checked on this machine"
    else
        fail "--device $dev failed (exit $rc) without one clean line:"
        cat "$work/probe.err"
    fi
    [ $fails -eq 0 ]
    exit $?
fi
pass "--device $dev opens"
if [ "$dev" = cuda ]; then
    o=$("$EAMARL" train --config configs/smoke.toml --device cuda:99 --episodes 1 --runs "$work/probe99" 2>&1)
    if [ $? -eq 2 ] && [ "$(echo "$o" | wc -l)" -eq 1 ]; then pass "cuda:99: $o"; else fail "cuda:99: $o"; fi
fi

# metric means of `eval --json` (name=value lines)
means() {
    "$EAMARL" eval --run "$1" --device "$2" --episodes 5 --json |
        tr -d ' \n' | grep -o '"name":"[a-z_ ]*","mean":[-0-9.e+]*' |
        sed 's/"name":"\([^"]*\)","mean":/\1=/'
}
# every mean of $1 within 1e-3 (relative, at least absolute 1e-3) of $2's
close() {
    paste -d' ' <(echo "$1") <(echo "$2") | awk -F'[ =]' '{
        a = $2; b = $4; s = (a < 0 ? -a : a); t = (b < 0 ? -b : b); if (t > s) s = t; if (s < 1) s = 1;
        d = a - b; if (d < 0) d = -d; if ($1 != $3 || d > 1e-3 * s) bad = 1 } END { exit bad }'
}

for trained_on in "$dev" flex; do
    other=$([ "$trained_on" = flex ] && echo "$dev" || echo flex)
    run="$work/runs/on-$trained_on"
    t0=$(date +%s%N)
    if "$EAMARL" train --config configs/smoke.toml --device "$trained_on" --episodes 40 \
        --runs "$work/runs" --name "on-$trained_on" --quiet >/dev/null; then
        pass "train 40 smoke episodes on $trained_on ($((($(date +%s%N) - t0) / 1000000)) ms)"
    else
        fail "train on $trained_on"
        continue
    fi
    a=$(means "$run" "$trained_on")
    b=$(means "$run" "$other")
    if [ -n "$a" ] && close "$a" "$b"; then
        pass "a checkpoint trained on $trained_on evaluates the same on $other: $(echo $b)"
    else
        fail "eval on $trained_on vs $other: [$(echo $a)] vs [$(echo $b)]"
    fi
    if "$EAMARL" train --resume "$run" --device "$other" --episodes 60 --quiet >/dev/null &&
        grep -q '"episodes": 60' "$run/summary.json" && grep -q "\"device\": \"$other\"" "$run/summary.json"; then
        pass "resume the $trained_on run on $other to 60 episodes"
    else
        fail "resume the $trained_on run on $other"
    fi
done

# wgpu asks the Wayland client library, which complains without one (harmless)
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$work}"
# the whole bench (quick sizes) on the small smoke config (every measurement's code path), then the update
# round at the paper's sizes (spread, batch 1024, hidden 128) phase by phase
echo "--- eamarl bench --config configs/smoke.toml --device $dev --repeats 1 --quick"
"$EAMARL" bench --config configs/smoke.toml --device "$dev" --repeats 1 --quick || fail "bench on $dev"
echo "--- eamarl bench --device $dev --profile 10 (spread MADDPG, batch 1024, hidden 128)"
"$EAMARL" bench --device "$dev" --profile 10 || fail "bench --profile on $dev"
# the same round under the simultaneous order, agent by agent and stacked (algo.stacked: one
# batched network per role; slower on CPUs, meant for devices where every op is a launch)
for stacked in false true; do
    cfg="$work/spread-simultaneous-stacked-$stacked.toml"
    printf 'name = "spread-sim"\nseed = 1\n[env]\nscenario = "simple_spread"\n[algo]\nupdate_order = "simultaneous"\nstacked = %s\n' \
        "$stacked" >"$cfg"
    echo "--- eamarl bench --device $dev --profile 10, update_order = simultaneous, stacked = $stacked"
    "$EAMARL" bench --config "$cfg" --device "$dev" --profile 10 || fail "bench --profile stacked=$stacked on $dev"
done

if [ $fails -eq 0 ]; then
    echo "gpu-check $dev: all checks passed"
else
    echo "gpu-check $dev: $fails check(s) failed"
fi
[ $fails -eq 0 ]
