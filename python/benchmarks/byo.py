"""What stepping a Python env from eamarl's trainer costs: mpe2's simple_spread_v3 driven by a
bare random-action loop vs by `eamarl.train` acting (warm-up longer than the run, so no update
runs), alternating, three rounds.

    target/py-venv/bin/python python/benchmarks/byo.py
"""

import tempfile
import time

import numpy as np
from mpe2 import simple_spread_v3

import eamarl


def bare(steps: int) -> float:
    env = simple_spread_v3.parallel_env()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    done, t = 0, time.perf_counter()
    while done < steps:
        while env.agents:
            env.step({a: int(rng.integers(5)) for a in env.agents})
            done += 1
        env.reset()
    return done / (time.perf_counter() - t)


def acting(episodes: int, run_dir: str) -> float:
    t = time.perf_counter()
    eamarl.train(simple_spread_v3.parallel_env, {"algo.warmup": 1_000_000,
                                                  "train.log_every": episodes},
                 run_dir=run_dir, episodes=episodes, device="flex", progress=False, force=True)
    return episodes * 25 / (time.perf_counter() - t)


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            print(f"mpe2, bare loop: {bare(5000):,.0f} steps/s   "
                  f"mpe2, eamarl.train acting: {acting(200, tmp + '/run'):,.0f} steps/s")
