"""The peers of `scripts/speed-table.sh`, on eamarl's bench task: spread (mpe2 simple_spread_v3,
N = 3, 25-step episodes), hidden 128, batch 1024, one update of every agent per 100 env steps.

- mpe2's env alone: joint steps/s of its parallel API with random discrete actions, one thread.
- BenchMARL's MADDPG (PyTorch, torchrl) on the same mpe2 env: ms per update round (one
  optimiser step of all 3 agents, batch 1024), acting steps/s (its collector, 100 steps per
  iteration), s / 1000 episodes (250 iterations of 100 steps) measured after a warm-up.
- The same on VMAS's simple_spread (vmas 1.5.2, BenchMARL's native vectorised path, its
  fastest): 4 vectorised envs x 25 steps per 100-frame iteration, everything else as above.
  Separate actors and critics per agent (share_policy_params / share_param_critic False), MLPs
  of two 128-unit layers, lr 0.01, gamma 0.95, tau 0.01, one env, CPU. BenchMARL's MADDPG is
  continuous-action only (mpe2's continuous_actions=True): the same shapes (5 action inputs).

Writes one JSON object. Usage: python peers.py --out FILE [--threads N] [--iters N]
       [--vmas-shared N ...]   (only BenchMARL's shared MADDPG on VMAS's spread with N agents)
"""

import argparse
import json
import statistics
import sys
import time
import types

import numpy as np


def mpe2_env_steps_per_s(steps: int, seed: int = 0) -> float:
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=False)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, 5, size=(steps, 3))
    agents = list(env.agents)
    t0 = time.perf_counter()
    for t in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: int(draws[t, i]) for i, a in enumerate(agents)})
    return steps / (time.perf_counter() - t0)


def pettingzoo_mpe_alias():
    """torchrl 0.11 looks envs up in `pettingzoo.utils.all_modules`, which in pettingzoo 1.27 no
    longer holds MPE (it moved to mpe2) and imports every family (atari needs its ROMs): give it
    mpe2's table instead."""
    import mpe2.all_modules

    envs = {k.split("/")[-1]: v for k, v in mpe2.all_modules.mpe_environments.items()}
    mod = types.ModuleType("pettingzoo.utils.all_modules")
    mod.all_environments = envs
    sys.modules["pettingzoo.utils.all_modules"] = mod


def benchmarl_maddpg(iters: int, warmup: int, on: str = "mpe2", n: int = 3,
                     shared: bool = False) -> dict:
    """BenchMARL's MADDPG on `on`: "mpe2" (simple_spread_v3 through its PettingZoo wrapper, one
    env) or "vmas" (VMAS's simple_spread, 4 vectorised envs), with `n` agents; `shared`: its
    default parameter sharing (one policy, one centralised critic for the team)."""
    pettingzoo_mpe_alias()
    import torch
    from benchmarl.algorithms import MaddpgConfig
    from benchmarl.environments import PettingZooTask, VmasTask
    from benchmarl.experiment import Experiment, ExperimentConfig
    import benchmarl.experiment.logger as blog
    from benchmarl.models.mlp import MlpConfig

    timers = []
    original = blog.Logger.log

    def log(self, d, step=None):
        if "timers/training_time" in d:
            timers.append(d)
        return original(self, d, step)

    blog.Logger.log = log

    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.share_policy_params = shared
    cfg.prefer_continuous_actions = True
    cfg.gamma = 0.95
    cfg.lr = 0.01
    cfg.adam_eps = 1e-8
    cfg.clip_grad_val = 0.5
    cfg.polyak_tau = 0.01
    cfg.max_n_frames = None
    cfg.max_n_iters = iters
    cfg.off_policy_collected_frames_per_batch = 100
    cfg.off_policy_n_envs_per_worker = 1 if on == "mpe2" else 4
    cfg.off_policy_n_optimizer_steps = 1
    cfg.off_policy_train_batch_size = 1024
    cfg.off_policy_memory_size = 1_000_000
    cfg.off_policy_init_random_frames = 0
    cfg.evaluation = False
    cfg.render = False
    cfg.loggers = []
    cfg.create_json = False
    cfg.checkpoint_interval = 0
    cfg.checkpoint_at_end = False
    cfg.save_folder = "/tmp"

    if on == "mpe2":
        task = PettingZooTask.SIMPLE_SPREAD.get_from_yaml()
        task.config.update({"max_cycles": 25, "N": 3, "local_ratio": 0.5})
    else:
        task = VmasTask.SIMPLE_SPREAD.get_from_yaml()
        task.config.update({"max_steps": 25, "n_agents": n})
    algo = MaddpgConfig.get_from_yaml()
    algo.share_param_critic = shared
    model = MlpConfig.get_from_yaml()
    model.num_cells = [128, 128]
    critic = MlpConfig.get_from_yaml()
    critic.num_cells = [128, 128]
    exp = Experiment(
        task=task,
        algorithm_config=algo,
        model_config=model,
        critic_model_config=critic,
        seed=0,
        config=exp_config_check(cfg),
    )
    exp.run()
    steady = timers[warmup:]
    train = statistics.median(d["timers/training_time"] for d in steady)
    collect = statistics.median(d["timers/collection_time"] for d in steady)
    it = statistics.median(d["timers/iteration_time"] for d in steady)
    return {
        "on": on,
        "n_agents": n,
        "shared": shared,
        "envs": cfg.off_policy_n_envs_per_worker,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "iterations_timed": len(steady),
        "update_round_ms": train * 1e3,
        "acting_steps_per_s": 100 / collect,
        "s_per_1000_episodes": it * 250,
    }


def exp_config_check(cfg):
    assert cfg.off_policy_collected_frames_per_batch == 100
    return cfg


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--iters", type=int, default=80)
    p.add_argument("--warmup", type=int, default=20)
    p.add_argument("--env-steps", type=int, default=50_000)
    p.add_argument("--out", required=True, help="where to write the JSON")
    p.add_argument("--vmas-shared", type=int, nargs="*", default=[],
                   help="only BenchMARL's shared MADDPG on VMAS with these agent counts")
    a = p.parse_args()
    import torch

    torch.set_num_threads(a.threads)
    if a.vmas_shared:
        out = {"threads": a.threads, "benchmarl_maddpg_vmas_shared": [
            benchmarl_maddpg(a.iters, a.warmup, on="vmas", n=n, shared=True)
            for n in a.vmas_shared]}
        with open(a.out, "w") as f:
            json.dump(out, f)
        return
    out = {
        "threads": a.threads,
        "mpe2_env_steps_per_s": mpe2_env_steps_per_s(a.env_steps),
        "benchmarl_maddpg": benchmarl_maddpg(a.iters, a.warmup),
        "benchmarl_maddpg_vmas": benchmarl_maddpg(a.iters, a.warmup, on="vmas"),
    }
    with open(a.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
