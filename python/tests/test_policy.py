"""eamarl.Policy: a trained run's actors from Python, giving the numbers `eamarl eval` prints."""

import json
import os
import subprocess

import numpy as np
import pytest

import eamarl
import eamarl.mpe
from eamarl import Policy

BIN = os.environ.get("EAMARL_BIN") or "eamarl"  # python/test.sh sets it


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    repo = os.path.join(os.path.dirname(__file__), "..", "..")
    subprocess.run([BIN, "train", "--config", os.path.join(repo, "configs/smoke.toml"),
                    "--runs", str(runs), "--name", "p", "--episodes", "60", "--quiet"],
                   check=True)
    return runs / "p"


def _eval_cli(run_dir, episodes, seed, greedy):
    args = [BIN, "eval", "--run", str(run_dir), "--episodes", str(episodes), "--seed", str(seed),
            "--json"] + (["--greedy"] if greedy else [])
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def _eval_python(run_dir, episodes, seed, greedy):
    policy = Policy.load(run_dir, seed=seed)
    env = policy.env()
    defs = env.metric_defs
    per_episode = []
    obs, _ = env.reset(seed=seed)
    for _ in range(episodes):
        acc = {n: [] for n, _ in defs}
        while env.agents:
            obs, rewards, term, trunc, infos = env.step(policy.act(obs, greedy=greedy))
            for n, v in env.step_metrics().items():
                acc[n].append(v)
        fold = {"mean": lambda v: sum(v) / len(v), "sum": sum, "last": lambda v: v[-1]}
        per_episode.append({n: fold[a](acc[n]) for n, a in defs})
        obs, _ = env.reset()
    return {n: sum(e[n] for e in per_episode) / episodes for n, _ in defs}


@pytest.mark.parametrize("greedy", [True, False])
def test_python_evaluation_gives_eval_numbers(run_dir, greedy):
    cli = _eval_cli(run_dir, 4, 5, greedy)
    mine = _eval_python(run_dir, 4, 5, greedy)
    metrics = {m["name"]: m["mean"] for m in cli["metrics"]} if isinstance(cli["metrics"], list) \
        else {k: v["mean"] for k, v in cli["metrics"].items()}
    assert set(metrics) == set(mine)
    for k in metrics:
        assert mine[k] == metrics[k], (k, mine, metrics)  # the same numbers, bit for bit


def test_discrete_actions_for_mpe2_style_envs(run_dir):
    policy = Policy.load(run_dir)
    env = eamarl.mpe.simple_spread_v3.parallel_env(N=len(policy.agents))
    obs, _ = env.reset(seed=1)
    acts = policy.act(obs, discrete=True)
    assert all(env.action_space(a).contains(acts[a]) for a in env.agents)
    env.step(acts)


def test_bad_inputs_are_clear_errors(run_dir, tmp_path):
    with pytest.raises(ValueError, match="checkpoint|cannot|missing"):
        Policy.load(tmp_path / "nothing")
    policy = Policy.load(run_dir)
    obs = {a: np.zeros(5) for a in policy.agents}
    with pytest.raises(ValueError, match="observations"):
        policy.act(obs)
    env = policy.env()
    obs, _ = env.reset(seed=0)
    obs[policy.agents[0]][0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        policy.act(obs)
