#!/usr/bin/env bash
# The Speed table of docs/speed.md, measured in one window: `eamarl bench` (flex and ndarray, threads 1
# and 2, spread under update_order = "simultaneous") beside what a user would run instead on the
# same task — BenchMARL's PyTorch MADDPG on mpe2's simple_spread_v3 and on VMAS's simple_spread
# (BenchMARL's native vectorised env, its fastest path), and mpe2's env alone (scripts/peers.py).
# The peers go into a throwaway venv (PEERS_VENV, default target/peers-venv; about 3 GB, torch's
# wheel with its CUDA libraries is PyPI's only Linux build); the raw JSON goes to
# target/speed-table/. Run it with nothing else on the machine: about 15 minutes here.
#
#   scripts/speed-table.sh [REPEATS]      (eamarl bench --repeats, default 3)
#   SHARING=0 scripts/speed-table.sh      (without the parameter-sharing table)
#   SHARING_ONLY=1 scripts/speed-table.sh (only the parameter-sharing table: no peers, no venv)
#   MANY_ONLY=1 scripts/speed-table.sh    (only the many-agent table: PIC's spread at N = 3 … 30,
#                                          MLP and PIC team critics, and BenchMARL shared on VMAS)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
venv=${PEERS_VENV:-target/peers-venv}
out=target/speed-table
[ "${SHARING_ONLY:-0}" = 1 ] && out=target/speed-sharing   # its own folder: no stale main table
[ "${MANY_ONLY:-0}" = 1 ] && out=target/speed-many
mkdir -p "$out"

cargo build --release -q
if [ "${MANY_ONLY:-0}" = 1 ]; then
    # the many-agent table alone: configs/many/nN_maddpg.toml (a shared actor and a team
    # critic) at the default schedule (one update per 100 steps), MLP and PIC critics, flex, one
    # thread; beside them BenchMARL's MADDPG with its default sharing on VMAS's spread
    for n in 3 6 15 30; do
        for critic in mlp pic; do
            echo "eamarl bench, PIC's spread N = $n, critic = $critic" >&2
            target/release/eamarl bench --config "configs/many/n${n}_maddpg.toml" --device flex \
                --threads 1 --repeats "${MANY_REPEATS:-1}" --set algo.critic="\"$critic\"" \
                --set algo.updates_per_interval=1 --set algo.buffer_capacity=200000 --json \
                >"$out/many-n$n-$critic.json"
        done
    done
    if [ ! -x "$venv/bin/python" ]; then
        python3 -m venv "$venv"
    fi
    "$venv/bin/pip" install -q torch==2.15.0 torchrl==0.11.1 tensordict==0.11.0 benchmarl==1.5.2 \
        vmas==1.5.2 mpe2==1.1.1 pettingzoo==1.27.0 numpy
    echo "peers: BenchMARL shared MADDPG on VMAS, N = 3, 15, 30" >&2
    "$venv/bin/python" scripts/peers.py --threads 1 --vmas-shared 3 15 30 \
        --out "$out/peers-many.json" >"$out/peers-many.log" 2>&1
    python3 scripts/speed_table.py "$out"
    exit 0
fi
if [ "${SHARING_ONLY:-0}" != 1 ] && [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
[ "${SHARING_ONLY:-0}" = 1 ] || "$venv/bin/pip" install -q torch==2.15.0 torchrl==0.11.1 \
    tensordict==0.11.0 benchmarl==1.5.2 vmas==1.5.2 mpe2==1.1.1 pettingzoo==1.27.0 numpy

set_order='algo.update_order="simultaneous"'
for threads in $([ "${SHARING_ONLY:-0}" = 1 ] || echo 1 2); do
    for device in flex ndarray; do
        echo "eamarl bench --device $device --threads $threads" >&2
        target/release/eamarl bench --device "$device" --threads "$threads" --set "$set_order" \
            --repeats "$repeats" --json >"$out/eamarl-$device-t$threads.json"
    done
    echo "peers (BenchMARL MADDPG, mpe2) with $threads torch thread(s)" >&2
    "$venv/bin/python" scripts/peers.py --threads "$threads" --out "$out/peers-t$threads.json" \
        >"$out/peers-t$threads.log" 2>&1
done

# parameter sharing as the agents grow (spread N = 3 … 24, MADDPG and EA3 per 1000 episodes,
# flex, one thread): unshared and share_params = "all"; SHARING_REPEATS (default 1: N = 24
# unshared takes minutes per repeat); SHARING=0 skips them
for n in $([ "${SHARING:-1}" = 0 ] || echo 3 6 12 24); do
    for share in false all; do
        value=$([ "$share" = false ] && echo false || echo "\"$share\"")
        echo "eamarl bench, spread N = $n, share_params = $share" >&2
        target/release/eamarl bench --device flex --threads 1 --repeats "${SHARING_REPEATS:-1}" \
            --set env.simple_spread.n_agents="$n" --set algo.share_params="$value" \
            --set algo.buffer_capacity=200000 --json \
            >"$out/sharing-n$n-$share.json"
    done
done

python3 scripts/speed_table.py "$out"
