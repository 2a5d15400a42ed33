#!/usr/bin/env bash
# Check a GPU device end to end: build eamarl with its cargo feature, then train, evaluate,
# resume and bench on it, and move checkpoints between it and the flex CPU device.
#
#   scripts/gpu-check.sh wgpu     # Vulkan/Metal/DX12; on a CPU-only Debian machine this
#                                 # installs Mesa's lavapipe (a real, slow, software Vulkan)
#   scripts/gpu-check.sh cuda     # NVIDIA; without a driver only the build and the clean
#                                 # error of --device cuda are checked; without github.com
#                                 # (see below) the build runs in a Debian sid root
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

# burn 0.22's CUDA backend links LLVM 23.1 (static archives), which tracel-llvm-bundler
# downloads from github.com at build time into $XDG_DATA_HOME/tracel. Where GitHub cannot be
# reached and no bundle is installed, Debian's own LLVM 23.1 (llvm-23-dev, in sid) stands in
# for the bundle. It is built against a newer C library than a stable Debian's, so the build
# and every check after it run inside a Debian sid root made here with debootstrap
# ($CARGO_TARGET_DIR/sid-root, ~3 GB; needs root and deb.debian.org), with the repository and
# rustup's toolchains mounted into it (below).
llvm_version=23.1.0-4
llvm_major=${llvm_version%%.*}
llvm_prefix=/usr/lib/llvm-$llvm_major # where Debian installs that major version
bundle="${XDG_DATA_HOME:-$HOME/.local/share}/tracel/tracel-llvm-$llvm_version"
if [ "$dev" = cuda ] && [ -z "${EAMARL:-}" ] && [ ! -e "$bundle/.tracel-llvm-installed" ] &&
    command -v curl >/dev/null && ! curl -sSfI --max-time 15 https://github.com >/dev/null 2>&1; then
    echo "github.com is unreachable and no LLVM bundle is installed in $bundle:"
    echo "building --features $features in a Debian sid root with Debian's LLVM in $llvm_prefix for the bundle"
    target=$(realpath -m "$CARGO_TARGET_DIR")
    case "$target/" in
    "$PWD"/*) rel=${target#"$PWD"/} ;;
    *)
        fail "CARGO_TARGET_DIR ($CARGO_TARGET_DIR) must lie inside the repository for the sid-root build"
        exit 1
        ;;
    esac
    cargo_home=$(realpath "${CARGO_HOME:-$HOME/.cargo}")
    rustup_home=$(realpath "${RUSTUP_HOME:-$HOME/.rustup}")
    if [ "$(id -u)" -ne 0 ] || [ ! -d "$rustup_home/toolchains" ]; then
        fail "the sid-root build needs root (debootstrap, chroot) and a rustup toolchain in $rustup_home"
        exit 1
    fi
    root="$target/sid-root"
    if [ ! -x "$root$llvm_prefix/bin/llvm-config" ]; then
        command -v debootstrap >/dev/null ||
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null 2>&1 ||
            { fail "apt-get install debootstrap"; exit 1; }
        mkdir -p "$target" && echo "debootstrap sid into $root"
        debootstrap --variant=minbase sid "$root" http://deb.debian.org/debian >"$target/debootstrap.log" 2>&1 ||
            { fail "debootstrap sid (log: $target/debootstrap.log)"; exit 1; }
        # a mirror snapshot older than its Release file's Valid-Until is still what we want
        echo 'Acquire::Check-Valid-Until "false";' >"$root/etc/apt/apt.conf.d/99eamarl-no-valid-until"
    fi
    # Mounted into the root: /proc; the repository read-only at /src with the target directory
    # writable over it; rustup's toolchains read-only. Nothing of the user's is writable in
    # there but the target directory, so a mount left behind by a killed run cannot let a later
    # `rm -rf target` reach the repository or the toolchains. Cargo's registry is copied in.
    under_root() { findmnt -rn -o TARGET | grep "^$root/" | sort -r; }
    for m in $(under_root); do umount -l "$m"; done # left by a killed run
    trap 'for m in $(under_root); do umount -l "$m"; done' EXIT
    bind() { # bind SOURCE DIR-IN-ROOT [ro]
        mkdir -p "$root$2" && mount --bind "$1" "$root$2" &&
            { [ "${3:-}" != ro ] || mount -o remount,bind,ro "$root$2"; }
    }
    mount -t proc proc "$root/proc" && bind "$PWD" /src ro && bind "$target" "/src/$rel" &&
        bind "$rustup_home" /root/.rustup ro || { fail "mount into $root"; exit 1; }
    if [ ! -d "$root/root/.cargo/registry" ]; then
        echo "copying cargo's registry and proxies into the sid root"
        mkdir -p "$root/root/.cargo" &&
            cp -a "$cargo_home/bin" "$cargo_home/registry" "$root/root/.cargo/" ||
            { fail "copy $cargo_home into $root"; exit 1; }
    fi
    cp /etc/resolv.conf "$root/etc/resolv.conf"
    in_root() { chroot "$root" env -i HOME=/root PATH=/root/.cargo/bin:/usr/bin:/bin TERM=dumb "$@"; }
    # llvm-config --libs names Polly too, which Debian packages apart; --system-libs names
    # z3, xml2 (llvm-23-dev brings their -dev packages), z and zstd (it does not)
    pkgs="llvm-$llvm_major-dev libpolly-$llvm_major-dev zlib1g-dev libzstd-dev gcc g++ libc6-dev make"
    if ! in_root dpkg -s $pkgs >/dev/null 2>&1; then
        echo "apt-get install $pkgs (in the sid root)"
        in_root bash -c "apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
            --no-install-recommends $pkgs" >"$target/sid-apt.log" 2>&1 ||
            { fail "apt-get install $pkgs in the sid root (log: $target/sid-apt.log)"; exit 1; }
    fi
    # the bundle's layout as the bundler reads it: bin/llvm-config and a sentinel. Debian's
    # llvm-config names z3 by its path (/usr/lib/x86_64-linux-gnu/libz3.so), which the bundler
    # turns into `-llibz3`: the stand-in hands such paths on as `-lz3`. Written once: the
    # bundler's build script reruns when the sentinel changes, and every LLVM user after it.
    standin="$root/opt/xdg/tracel/tracel-llvm-$llvm_version"
    if [ ! -e "$standin/.tracel-llvm-installed" ]; then
        mkdir -p "$standin/bin"
        printf '#!/bin/bash\nset -o pipefail\n%s/bin/llvm-config "$@" | sed "s#[^ ]*/lib\\([^ /]*\\)\\.so\\b#-l\\1#g"\n' \
            "$llvm_prefix" >"$standin/bin/llvm-config"
        chmod +x "$standin/bin/llvm-config"
        touch "$standin/.tracel-llvm-installed"
    fi
    start=$(date +%s)
    if in_root bash -c "cd /src && XDG_DATA_HOME=/opt/xdg CARGO_TARGET_DIR=/src/$rel/build \
        cargo build --release --features $features"; then
        pass "cargo build --release --features $features in the sid root, Debian's LLVM $(in_root "$llvm_prefix/bin/llvm-config" --version) ($(($(date +%s) - start)) s)"
    else
        fail "cargo build --release --features $features in the sid root"
        exit 1
    fi
    echo "--- the checks, in the sid root (the binary needs its C library)"
    in_root bash -c "cd /src && EAMARL=/src/$rel/build/release/eamarl CARGO_TARGET_DIR=/src/$rel/build \
        bash scripts/gpu-check.sh $dev"
    exit $?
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
