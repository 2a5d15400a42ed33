"""Wall time and minor page faults of one `eamarl.train` in this (fresh) process: eamarl's own
simple_spread_v3 through the PettingZoo API, MADDPG, flex, one thread, warmup 2000 steps. The
faults count memory mapped and touched again and again; compare two builds of the package by
running this once per build, alternating (the page faults depend on what the process allocated
before, so one run per process).

    target/py-venv/bin/python python/benchmarks/train_memory.py [--agents 12] [--share all]
        [--episodes 400] [--runs-dir /tmp/eamarl-train-memory]
"""

import argparse
import json
import os
import resource
import time

import eamarl
from eamarl.mpe import simple_spread_v3


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--agents", type=int, default=3)
    p.add_argument("--share", choices=["false", "actor", "all"], default="false")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--runs-dir", default="/tmp/eamarl-train-memory")
    a = p.parse_args()
    share = False if a.share == "false" else a.share
    agents = [f"agent_{i}" for i in range(a.agents)]
    config = os.path.join(os.path.dirname(__file__), "..", "..", "configs", "spread", "maddpg.toml")
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    t0 = time.perf_counter()
    s = eamarl.train(simple_spread_v3.parallel_env, config,
                     run_dir=os.path.join(a.runs_dir, f"spread{a.agents}-{a.share}"),
                     groups=[agents], env_kwargs={"N": a.agents}, episodes=a.episodes,
                     threads=1, device="flex", force=True, progress=False,
                     set={"algo.share_params": share, "algo.warmup": 2000,
                          "algo.buffer_capacity": 200_000})
    wall = time.perf_counter() - t0
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
    print(json.dumps({"agents": a.agents, "share_params": a.share, "episodes": a.episodes,
                      "update_rounds": s["update_rounds"], "wall_s": round(wall, 2),
                      "page_faults": faults,
                      "page_faults_per_round": round(faults / max(s["update_rounds"], 1))}))


if __name__ == "__main__":
    main()
