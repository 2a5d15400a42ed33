"""Steps per second of eamarl's Python environments against mpe2's, measured side by side in
one process (alternating, medians of the repeats): the PettingZoo parallel API (eamarl's
simple_spread_v3 vs mpe2's, one env), and eamarl.mpe.VecEnv with many worlds per call.
Random discrete actions, drawn before timing; episodes of 25 steps with resets.

    target/py-venv/bin/python python/benchmarks/bench.py [--repeats 5] [--num-envs 1024]
"""

import argparse
import json
import statistics
import time

import numpy as np


def parallel_steps_per_s(module, steps, seed=0):
    env = module.parallel_env(N=3, max_cycles=25)
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    draws = np.random.default_rng(seed).integers(0, 5, size=(steps, len(agents))).tolist()
    t0 = time.perf_counter()
    for t in range(steps):
        if not env.agents:
            env.reset()
        env.step(dict(zip(agents, draws[t])))
    return steps / (time.perf_counter() - t0)


def vec_steps_per_s(num_envs, steps, seed=0):
    from eamarl.mpe import VecEnv

    vec = VecEnv("simple_spread_v3", num_envs, seed=seed, N=3, max_cycles=25)
    vec.reset(seed=seed)
    draws = np.random.default_rng(seed).integers(0, 5, size=(steps, num_envs, 3))
    t0 = time.perf_counter()
    for t in range(steps):
        vec.step(draws[t])
    return num_envs * steps / (time.perf_counter() - t0)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--num-envs", type=int, default=1024)
    a = p.parse_args()
    import eamarl.mpe.simple_spread_v3 as ours
    import mpe2.simple_spread_v3 as ref

    runs = {"mpe2": [], "eamarl": [], "vec": []}
    for _ in range(a.repeats):
        runs["mpe2"].append(parallel_steps_per_s(ref, 5_000))
        runs["eamarl"].append(parallel_steps_per_s(ours, 50_000))
        runs["vec"].append(vec_steps_per_s(a.num_envs, 500))
    med = {k: statistics.median(v) for k, v in runs.items()}
    out = {
        "mpe2_parallel_steps_per_s": med["mpe2"],
        "eamarl_parallel_steps_per_s": med["eamarl"],
        "parallel_ratio": med["eamarl"] / med["mpe2"],
        "num_envs": a.num_envs,
        "vecenv_joint_steps_per_s": med["vec"],
        "vecenv_ratio": med["vec"] / med["mpe2"],
        "samples": runs,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
