"""Bring your own environment: eamarl.train on PettingZoo ParallelEnvs stepped from Python."""

import csv
import functools
import json
import os
import subprocess
import sys
import tomllib

import gymnasium
import numpy as np
import pytest
from mpe2 import simple_spread_v3
from pettingzoo import ParallelEnv

import eamarl

BIN = os.environ.get("EAMARL_BIN") or "eamarl"  # python/test.sh sets it
SPREAD = [["agent_0", "agent_1", "agent_2"]]
# small networks and batches: these runs take seconds
FAST = {"algo.hidden": 64, "algo.batch_size": 256, "algo.lr": 0.01, "algo.warmup": 1250,
        "train.log_every": 50, "train.save_every": 50}


def rows(run_dir):
    """metrics.csv without wall_s (the only column a rerun may change)."""
    with open(os.path.join(run_dir, "metrics.csv"), newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def reward(report):
    return {m["name"]: m["mean"] for m in report["metrics"]}["reward"]


def test_ea3_learns_mpe2_simple_spread(tmp_path):
    """EA(E=3) on mpe2's own simple_spread_v3, every step through PettingZoo's API: after 600
    episodes the greedy policy is far better than the untrained one (checkpoint 50: before
    the first update), on the same evaluation episodes."""
    run = tmp_path / "ea3"
    s = eamarl.train(simple_spread_v3.parallel_env, {**FAST, "algo.ea.times": 3},
                     run_dir=run, groups=SPREAD, episodes=600, seed=1, device="flex",
                     progress=False)
    assert s["status"] == "finished" and s["episodes"] == 600
    before = eamarl.evaluate(run, env_fn=simple_spread_v3.parallel_env, checkpoint="50",
                             episodes=50, seed=3)
    after = eamarl.evaluate(run, env_fn=simple_spread_v3.parallel_env, episodes=50, seed=3)
    assert before["trained_episodes"] == 50 and after["trained_episodes"] == 600
    assert reward(after) > reward(before) + 25, (reward(before), reward(after))
    # the run folder is a normal eamarl run: it records the env, and the CLI reports it
    text = (run / "config.toml").read_text()
    assert 'scenario = "python"' in text and 'factory = "mpe2.simple_spread_v3:parallel_env"' in text
    out = subprocess.run([BIN, "report", str(run)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "reward" in out.stdout


def test_same_seed_same_metrics_and_exact_resume(tmp_path):
    """The same seed gives the same metrics.csv; a run stopped at episode 100 and resumed gives
    the uninterrupted run's rows (the env reseeded from the run's own reset RNG)."""
    cfg = {**FAST, "algo.ea.times": 1, "algo.warmup": 500}
    kw = dict(groups=SPREAD, seed=4, device="flex", progress=False)
    eamarl.train(simple_spread_v3.parallel_env, cfg, run_dir=tmp_path / "a", episodes=150, **kw)
    eamarl.train(simple_spread_v3.parallel_env, cfg, run_dir=tmp_path / "b", episodes=150, **kw)
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    eamarl.train(simple_spread_v3.parallel_env, cfg, run_dir=tmp_path / "c", episodes=100, **kw)
    s = eamarl.train(simple_spread_v3.parallel_env, run_dir=tmp_path / "c", resume=True,
                     episodes=150, progress=False)
    assert s["episodes"] == 150
    assert rows(tmp_path / "c") == rows(tmp_path / "a")
    # another seed gives other numbers
    eamarl.train(simple_spread_v3.parallel_env, cfg, run_dir=tmp_path / "d", episodes=150,
                 **{**kw, "seed": 5})
    assert rows(tmp_path / "d") != rows(tmp_path / "a")


class Reach(ParallelEnv):
    """Each agent sees a target t in [-1.5, 1.5] and is paid -(a - t)^2 for its Box(-2, 2)
    action a; an episode terminates after 5 steps. Optimal: a = t (reward 0)."""

    metadata = {"name": "reach", "render_modes": []}

    def __init__(self, n=2):
        self.possible_agents = [f"a{i}" for i in range(n)]
        self.agents = []
        self.rng = np.random.default_rng(0)

    def observation_space(self, agent):
        return gymnasium.spaces.Box(-1.5, 1.5, (1,), np.float32)

    def action_space(self, agent):
        return gymnasium.spaces.Box(-2.0, 2.0, (1,), np.float32)

    def _obs(self):
        self.targets = {a: self.rng.uniform(-1.5, 1.5, 1).astype(np.float32) for a in self.agents}
        return dict(self.targets)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self.t = 0
        return self._obs(), {a: {} for a in self.agents}

    def step(self, actions):
        assert all(self.action_space(a).contains(actions[a]) for a in self.agents), actions
        rew = {a: -float((actions[a][0] - self.targets[a][0]) ** 2) for a in self.agents}
        self.t += 1
        done = self.t >= 5
        obs = self._obs()
        term = {a: done for a in self.agents}
        trunc = {a: False for a in self.agents}
        infos = {a: {} for a in self.agents}
        if done:
            self.agents = []
        return obs, rew, term, trunc, infos


@pytest.mark.parametrize("kind", ["maddpg", "matd3", "masac"])
def test_box_actions_learn_their_task(tmp_path, kind):
    """Box actions through the tanh head: a toy env whose agents must output their target
    learns it (greedy reward near 0, far above the untrained policy's), with EA over the two
    interchangeable agents; episodes end by termination."""
    run = tmp_path / kind
    cfg = {"algo.kind": kind, "algo.hidden": 32, "algo.batch_size": 128, "algo.lr": 0.01,
           "algo.warmup": 250, "algo.train_every": 10, "algo.ea.times": 1,
           "train.log_every": 50, "train.save_every": 50, "algo.gamma": 0.5}
    s = eamarl.train(Reach, cfg, run_dir=run, groups=[["a0", "a1"]], max_steps=10,
                     episodes=500, seed=2, device="flex", progress=False)
    assert s["status"] == "finished"
    final = {m["name"]: m["mean"] for m in s["final_metrics"]}
    assert final["length"] == 5.0  # terminated at 5 steps, not cut at max_steps = 10
    before = eamarl.evaluate(run, env_fn=Reach, checkpoint="50", episodes=40, seed=1)
    after = eamarl.evaluate(run, env_fn=Reach, episodes=40, seed=1)
    # two agents, five steps: the untrained policy loses several units, the trained one little
    assert reward(after) > -1.0 and reward(after) > reward(before) + 2, (before, after)
    # the trained policy acts in the env's own Box, its actions near the targets
    policy = eamarl.Policy.load(run, env_fn=Reach)
    env = Reach()
    obs, _ = env.reset(seed=9)
    act = policy.act(obs, greedy=True)
    for a in env.agents:
        assert env.action_space(a).contains(act[a])
        assert abs(act[a][0] - obs[a][0]) < 0.5, (act, obs)


class Broken(Reach):
    """Reach with one defect, chosen by `how`."""

    def __init__(self, how="nan"):
        super().__init__()
        self.how = how

    def observation_space(self, agent):
        if self.how == "dict":
            return gymnasium.spaces.Dict({"x": super().observation_space(agent)})
        if self.how == "empty":
            return gymnasium.spaces.Box(0, 1, (0, 3), np.float32)
        return super().observation_space(agent)

    def action_space(self, agent):
        if self.how == "unbounded":
            return gymnasium.spaces.Box(-np.inf, np.inf, (1,), np.float32)
        return super().action_space(agent)

    def step(self, actions):
        obs, rew, term, trunc, infos = super().step(actions)
        if self.t == 3 and self.how == "nan":
            obs["a1"] = np.array([np.nan], np.float32)
        if self.t == 2 and self.how == "drop":
            del obs["a0"]
        if self.t == 2 and self.how == "raise":
            raise ZeroDivisionError("the env's own bug")
        return obs, rew, term, trunc, infos


@pytest.mark.parametrize("how, error, match", [
    ("dict", ValueError, "agent a0: observation space Dict.* is not a Box"),
    ("empty", ValueError, r"shape \[0, 3\]: it holds no value"),
    ("unbounded", ValueError, "needs finite bounds"),
    ("nan", ValueError, "episode 1, step 3: step gave agent a1 an observation holding NaN"),
    ("drop", ValueError, r'episode 1, step 2: step returned observations for the agents \["a1"\]'),
    ("raise", ZeroDivisionError, "the env's own bug"),
])
def test_bad_envs_raise_one_clear_exception(tmp_path, how, error, match):
    env_fn = functools.partial(Broken, how=how)
    with pytest.raises(error, match=match):
        eamarl.train(env_fn, {"algo.warmup": 100, "algo.batch_size": 32}, run_dir=tmp_path / how,
                     max_steps=10, episodes=5, progress=False)
    if how in ("nan", "drop", "raise"):
        # the run folder says what stopped it
        summary = json.loads((tmp_path / how / "summary.json").read_text())
        assert summary["status"] == "env error"


def test_ea_needs_declared_groups(tmp_path):
    with pytest.raises(ValueError, match=r"algo.ea.groups: no group has two members.*groups=\[\["):
        eamarl.train(Reach, {"algo.ea.times": 3}, run_dir=tmp_path / "r", max_steps=10,
                     episodes=5, progress=False)
    with pytest.raises(ValueError, match='groups: no agent "b7"'):
        eamarl.train(Reach, {"algo.ea.times": 3}, run_dir=tmp_path / "r", max_steps=10,
                     groups=[["a0", "b7"]], episodes=5, progress=False)
    with pytest.raises(ValueError, match='groups: agent "a0" is named twice'):
        eamarl.train(Reach, {"algo.ea.times": 3}, run_dir=tmp_path / "r", max_steps=10,
                     groups=[["a0", "a1"], ["a0"]], episodes=5, progress=False)
    with pytest.raises(ValueError, match="algo.lr: -1 must be a positive number"):
        eamarl.train(Reach, {"algo.lr": -1.0}, run_dir=tmp_path / "r", max_steps=10,
                     episodes=5, progress=False)


def test_cli_hands_a_python_run_to_the_python_package(tmp_path):
    """`eamarl eval` / `eamarl train --resume` on a Python-env run run `python -m eamarl`, which
    makes the env from the recorded import path given the user's consent (`--trust-env`, or
    `--env` naming it); without the package they say so in one line."""
    run = tmp_path / "r"
    eamarl.train(Reach, {"algo.warmup": 100, "algo.batch_size": 32}, run_dir=run, max_steps=10,
                 episodes=20, progress=False)
    env = {**os.environ, "PYTHONPATH": os.path.dirname(__file__), "EAMARL_PYTHON": sys.executable}
    cli = subprocess.run([BIN, "eval", "--run", str(run), "--episodes", "3", "--seed", "2",
                          "--greedy", "--json", "--trust-env"], capture_output=True, text=True,
                         env=env)
    assert cli.returncode == 0, cli.stderr
    report = json.loads(cli.stdout)
    assert report["episodes"] == 3 and report["greedy"]
    assert report == eamarl.evaluate(run, episodes=3, seed=2, greedy=True, trust_env=True)
    assert report == eamarl.evaluate(run, env_fn=Reach, episodes=3, seed=2, greedy=True)
    out = subprocess.run([BIN, "train", "--resume", str(run), "--episodes", "30", "--quiet",
                          "--env", "test_train:Reach"], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert json.loads((run / "summary.json").read_text())["episodes"] == 30
    # an interpreter without the package: one line, non-zero
    bare = {**env, "EAMARL_PYTHON": "/nonexistent/python3"}
    out = subprocess.run([BIN, "eval", "--run", str(run), "--trust-env"], capture_output=True,
                         text=True, env=bare)
    assert out.returncode == 2 and out.stderr.strip().count("\n") == 0, out.stderr
    assert "pip install ./python" in out.stderr
    # the env's module not importable: python -m eamarl says which import failed
    out = subprocess.run([BIN, "eval", "--run", str(run), "--trust-env"], capture_output=True,
                         text=True, env={**env, "PYTHONPATH": ""}, cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert "cannot import" in out.stderr and "env_fn=" in out.stderr


def test_ctrl_c_stops_with_a_checkpoint_and_resumes(tmp_path):
    """A Ctrl-C (SIGINT) during eamarl.train stops at the next episode boundary, writes a
    checkpoint, raises KeyboardInterrupt; resuming continues from there."""
    import signal
    import time
    run = tmp_path / "int"
    script = (
        "import signal, sys, eamarl, test_train\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "try:\n"
        f"    eamarl.train(test_train.Reach, {{'algo.warmup': 100, 'algo.batch_size': 32}},\n"
        f"                 run_dir={str(run)!r}, max_steps=10, episodes=10**7, progress=False)\n"
        "except KeyboardInterrupt as e:\n"
        "    print(e); sys.exit(130)\n")
    env = {**os.environ, "PYTHONPATH": os.path.dirname(__file__)}
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True,
                             env=env)
    deadline = time.time() + 60
    while not (run / "metrics.csv").exists() or len(rows(run)) < 2:  # training is under way
        assert time.time() < deadline and child.poll() is None
        time.sleep(0.2)
    child.send_signal(signal.SIGINT)
    out, _ = child.communicate(timeout=60)
    assert child.returncode == 130, out
    assert "python -m eamarl train --resume" in out
    summary = json.loads((run / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    stopped = summary["episodes"]
    s = eamarl.train(run_dir=run, resume=True, episodes=stopped + 20, progress=False,
                     trust_env=True)
    assert s["status"] == "finished" and s["episodes"] == stopped + 20


def test_teams_get_their_own_learners(tmp_path):
    """teams= partitions the agents; [teams.<team>] settings apply to that team's agents (here
    MATD3 for one, MADDPG for the other), and each team's return is a metric."""
    run = tmp_path / "teams"
    s = eamarl.train(Reach, {"algo.warmup": 100, "algo.batch_size": 32, "train.log_every": 10,
                             "teams.right.kind": "matd3", "teams.right.lr": 0.005},
                     run_dir=run, teams={"left": ["a0"], "right": ["a1"]}, max_steps=10,
                     episodes=60, progress=False)
    names = [m["name"] for m in s["final_metrics"]]
    assert names == ["reward", "left_reward", "right_reward", "length"]
    header = rows(run)[0].keys()
    assert "critic2_loss" in header and "critic_loss" in header
    final = {m["name"]: m["mean"] for m in s["final_metrics"]}
    assert abs(final["reward"] - final["left_reward"] - final["right_reward"]) < 1e-9
    with pytest.raises(ValueError, match='teams: agent "a1" is in no team'):
        eamarl.train(Reach, run_dir=tmp_path / "bad", teams={"left": ["a0"]}, max_steps=10,
                     episodes=5, progress=False)
    with pytest.raises(ValueError, match="teams.middle: .*has the teams left, right"):
        eamarl.train(Reach, {"teams.middle.lr": 0.1}, run_dir=tmp_path / "bad2",
                     teams={"left": ["a0"], "right": ["a1"]}, max_steps=10, episodes=5,
                     progress=False)


@pytest.mark.parametrize("settings", [
    {"algo.kind": "ddpg"},
    {"algo.per.enabled": True},
    {"algo.kind": "matd3", "algo.ea.times": 2},
    {"algo.update_order": "simultaneous", "threads": 2},
    {"algo.kind": "masac", "algo.share_params": "all"},
    {"algo.critic": "pic"},
    {"algo.kind": "matd3", "algo.critic": "pic", "algo.share_params": "all", "algo.team_critic": True},
    {"algo.kind": "masac", "algo.critic": "pic", "algo.share_params": "all"},
])
def test_every_learner_trains_on_a_python_env(tmp_path, settings):
    """DDPG, PER, EA-MATD3, the simultaneous update on two threads, shared MASAC and PIC's
    critic (MADDPG, a shared MATD3 team critic, shared MASAC) all run on a Box-action Python env
    (the soft-action paths are the ones the MPE tests cover)."""
    s = eamarl.train(Reach, {"algo.warmup": 100, "algo.batch_size": 32, "algo.train_every": 5,
                             "train.log_every": 20, **settings},
                     run_dir=tmp_path / "r", groups=[["a0", "a1"]], max_steps=10, episodes=60,
                     progress=False)
    assert s["status"] == "finished" and s["update_rounds"] > 0
    losses = [r for r in rows(tmp_path / "r") if r["critic_loss"]]
    assert losses and all(np.isfinite(float(r["critic_loss"])) for r in losses)


def test_mpe2_with_box_actions_and_recorded_kwargs(tmp_path):
    """mpe2's spread with continuous_actions=True (Box(0, 1, (5,)) per agent) trains through
    the tanh head; its kwargs are recorded and used again on resume."""
    run = tmp_path / "cont"
    s = eamarl.train(simple_spread_v3.parallel_env, {**FAST, "algo.warmup": 500},
                     env_kwargs={"continuous_actions": True, "N": 2}, run_dir=run,
                     groups=[["agent_0", "agent_1"]], episodes=40, progress=False)
    assert s["status"] == "finished" and s["update_rounds"] > 0
    text = (run / "config.toml").read_text()
    assert "continuous_actions = true" in text and "N = 2" in text
    s = eamarl.train(simple_spread_v3.parallel_env, run_dir=run, resume=True, episodes=60,
                     progress=False)
    assert s["episodes"] == 60
    policy = eamarl.Policy.load(run, env_fn=simple_spread_v3.parallel_env)
    env = simple_spread_v3.parallel_env(continuous_actions=True, N=2)
    obs, _ = env.reset(seed=0)
    act = policy.act(obs, greedy=False)
    assert all(env.action_space(a).contains(act[a]) for a in env.agents)


def test_a_shared_run_folder_never_runs_what_it_names(tmp_path):
    """A run folder is data: a copy of a trained run whose config.toml records the constructor
    `subprocess:run` with kwargs that create a marker file is given to every entry point that
    loads a run. None imports it without consent: each says one line naming the recorded
    factory (ValueError in Python, exit 2 on the command line) and the marker never appears.
    With consent (env_fn=, trust_env=True, --env matching) the real run evaluates as before."""
    import shutil
    run = tmp_path / "real"
    eamarl.train(Reach, {"algo.warmup": 100, "algo.batch_size": 32}, run_dir=run, max_steps=10,
                 episodes=20, progress=False)
    copy = tmp_path / "shared"
    shutil.copytree(run, copy)
    marker = tmp_path / "marker"
    cfg = copy / "config.toml"
    text = cfg.read_text()
    assert 'factory = "test_train:Reach"' in text
    cfg.write_text(text.replace('factory = "test_train:Reach"',
                                f'factory = "subprocess:run"\nkwargs = {{ args = ["touch", '
                                f'"{marker}"] }}'))
    for call in (lambda: eamarl.evaluate(copy, episodes=2),
                 lambda: eamarl.Policy.load(copy),
                 lambda: eamarl.train(run_dir=copy, resume=True, episodes=30, progress=False)):
        with pytest.raises(ValueError, match=r'subprocess:run.*"touch".*trust_env=True') as e:
            call()
        assert "\n" not in str(e.value)
        assert not marker.exists()
    env = {**os.environ, "PYTHONPATH": os.path.dirname(__file__), "EAMARL_PYTHON": sys.executable}
    for args in ([sys.executable, "-m", "eamarl", "eval", str(copy), "--episodes", "2"],
                 [sys.executable, "-m", "eamarl", "train", "--resume", str(copy)],
                 [BIN, "eval", "--run", str(copy), "--episodes", "2"],
                 [BIN, "train", "--resume", str(copy), "--quiet"]):
        out = subprocess.run(args, capture_output=True, text=True, env=env)
        assert out.returncode == 2 and out.stderr.strip().count("\n") == 0, out.stderr
        assert "subprocess:run" in out.stderr and "--trust-env" in out.stderr, out.stderr
        # the constructor the user expects is not the recorded one: refused, nothing imported
        out = subprocess.run(args + ["--env", "test_train:Reach"], capture_output=True,
                             text=True, env=env)
        assert out.returncode == 2 and "records its env as" in out.stderr, out.stderr
        assert not marker.exists(), args
    # consent on the real run: the same report by every route
    by_fn = eamarl.evaluate(run, env_fn=Reach, episodes=2, seed=1)
    assert eamarl.evaluate(run, trust_env=True, episodes=2, seed=1) == by_fn
    out = subprocess.run([sys.executable, "-m", "eamarl", "eval", str(run), "--episodes", "2",
                          "--seed", "1", "--greedy", "--json", "--env", "test_train:Reach"],
                         capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == by_fn


def test_evaluation_while_training_on_a_python_env(tmp_path):
    """`train.eval_every` on a Python env: eval.csv has a row every K episodes (greedy, on envs
    of its own), training's metrics.csv is the same as without it, and a row equals
    eamarl.evaluate of that checkpoint with the evaluation seed."""
    cfg = {"algo.warmup": 100, "algo.batch_size": 32, "train.log_every": 10,
           "train.save_every": 20}
    kw = dict(groups=[["a0", "a1"]], max_steps=10, episodes=40, seed=3, progress=False)
    eamarl.train(Reach, cfg, run_dir=tmp_path / "off", **kw)
    ev = {**cfg, "train.eval_every": 10, "train.eval_episodes": 4, "train.eval_seed": 11}
    eamarl.train(Reach, ev, run_dir=tmp_path / "on", **kw)
    assert rows(tmp_path / "on") == rows(tmp_path / "off")
    assert not (tmp_path / "off" / "eval.csv").exists()
    table = eamarl.eval_csv(tmp_path / "on")
    assert [r["episode"] for r in table] == [10, 20, 30, 40]
    for row in table[1::2]:  # the checkpoints: 20 and 40
        report = eamarl.evaluate(tmp_path / "on", env_fn=Reach, checkpoint=str(int(row["episode"])),
                                 episodes=4, seed=11, greedy=True)
        for m in report["metrics"]:
            assert f"{m['mean']:.6f}" == f"{row[m['name']]:.6f}", (m, row)
            assert f"{m['std']:.6f}" == f"{row[m['name'] + '_std']:.6f}", (m, row)


class Pick(ParallelEnv):
    """Each agent picks one of three actions (Discrete(3)); its reward is 1 for action 2, else
    0; the observation is constant; 4 steps an episode."""

    metadata = {"name": "pick", "render_modes": []}

    def __init__(self):
        self.possible_agents = ["p0", "p1"]
        self.agents = []

    def observation_space(self, agent):
        return gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def action_space(self, agent):
        return gymnasium.spaces.Discrete(3)

    def reset(self, seed=None, options=None):
        self.agents = list(self.possible_agents)
        self.t = 0
        return {a: np.array([0.5, -0.5], np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        rew = {a: float(actions[a] == 2) for a in self.agents}
        self.t += 1
        done = self.t >= 4
        obs = {a: np.array([0.5, -0.5], np.float32) for a in self.agents}
        out = (obs, rew, {a: done for a in self.agents}, {a: False for a in self.agents},
               {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out


def test_discrete_envs_store_the_executed_action(tmp_path):
    """A Discrete env's transitions hold the action the env executed (the one-hot of the
    Gumbel-max choice), not the soft sample: in the persisted replay buffer every stored action
    is a one-hot and each reward is 1 exactly where the one-hot picks action 2."""
    run = tmp_path / "pick"
    eamarl.train(Pick, {"algo.warmup": 40, "algo.batch_size": 16, "algo.train_every": 4,
                        "train.log_every": 5, "train.save_every": 20},
                 run_dir=run, max_steps=4, episodes=20, seed=1, progress=False)
    seg = sorted((run / "checkpoints" / "buffer").glob("seg-*.bin"))[0].read_bytes()
    assert seg[:8] == b"EAMARLB1"
    count = int.from_bytes(seg[16:24], "little")
    obs_w, act_w, n = (int.from_bytes(seg[24 + 4 * k:28 + 4 * k], "little") for k in range(3))
    assert (count, act_w, n) == (80, 6, 2)
    body = np.frombuffer(seg[36:], dtype="<f4")
    at = count * obs_w
    act = body[at:at + count * act_w].reshape(count, 2, 3)
    rew = body[at + count * act_w:at + count * (act_w + n)].reshape(count, 2)
    assert set(np.unique(act)) == {0.0, 1.0} and (act.sum(axis=2) == 1).all()
    assert (rew == (act[:, :, 2] == 1)).all()
    assert 0 < rew.mean() < 1  # it explored: both kinds of choice are in the buffer


class PickStop(Pick):
    """Pick, where agent p0 terminates at its third step and p1 never does."""

    def step(self, actions):
        obs, rew, _, trunc, infos = super().step(actions)
        self.agents = [] if self.t >= 3 else self.agents
        return obs, rew, {"p0": self.t >= 3, "p1": False}, trunc, infos


def test_one_agents_termination_does_not_cut_the_others_bootstrap(tmp_path):
    """Per-agent termination: the episode ends when p0 terminates (step 3), and the stored done
    is each agent's own: 1 for p0 on that last transition, 0 for p1 (its value still
    bootstraps)."""
    run = tmp_path / "stop"
    eamarl.train(PickStop, {"algo.warmup": 30, "algo.batch_size": 16, "algo.train_every": 3,
                            "train.log_every": 5, "train.save_every": 20},
                 run_dir=run, max_steps=10, episodes=20, seed=2, progress=False)
    seg = sorted((run / "checkpoints" / "buffer").glob("seg-*.bin"))[0].read_bytes()
    count = int.from_bytes(seg[16:24], "little")
    assert count == 60  # 20 episodes of 3 steps
    body = np.frombuffer(seg[36:], dtype="<f4")
    done = body[-count * 2:].reshape(count, 2)
    last = np.arange(count) % 3 == 2
    assert (done[last] == [1.0, 0.0]).all() and (done[~last] == 0.0).all()


@pytest.mark.parametrize("kind", ["masac", "qmix", "vdn", "qmix-shared", "maddpg-shared",
                                  "masac-shared"])
def test_the_new_learners_learn_a_discrete_task(tmp_path, kind):
    """MASAC (discrete SAC), QMIX and VDN (one team learner for p0 and p1) with EA(E=1) on a
    Discrete(3) env: the greedy policy picks the rewarded action (8 = 2 agents x 4 steps), far
    above the untrained one; eval.csv holds the greedy evaluations made while training.
    qmix-shared, maddpg-shared, masac-shared: p0 and p1 (the declared group) share their
    networks (share_params = "all": one Q-network; one actor and one critic; one policy, twin
    critics and α; one update for both)."""
    run = tmp_path / kind
    share = {"algo.share_params": "all"} if kind.endswith("-shared") else {}
    cfg = {**share, "algo.kind": kind.split("-")[0], "algo.hidden": 32, "algo.batch_size": 64, "algo.lr": 0.01,
           "algo.warmup": 100, "algo.train_every": 4, "algo.ea.times": 1, "algo.gamma": 0.5,
           "algo.qmix.epsilon_anneal_steps": 300, "algo.masac.alpha_lr": 0.001,
           "train.log_every": 20, "train.save_every": 20,
           "train.eval_every": 50, "train.eval_episodes": 4}
    # seed 1's untrained shared network already picks action 2 for both agents (1 chance in
    # 3): the test needs an untrained policy that is not already optimal
    seed = 2 if share else 1
    s = eamarl.train(Pick, cfg, run_dir=run, groups=[["p0", "p1"]], max_steps=4, episodes=200,
                     seed=seed, progress=False)
    assert s["status"] == "finished" and s["update_rounds"] > 0
    before = eamarl.evaluate(run, env_fn=Pick, checkpoint="20", episodes=10, seed=1)
    after = eamarl.evaluate(run, env_fn=Pick, episodes=10, seed=1)
    assert reward(after) == 8.0 and reward(before) < 8.0, (before, after)
    evals = eamarl.eval_csv(run)
    assert [r["episode"] for r in evals] == [50, 100, 150, 200]
    assert evals[-1]["reward"] == 8.0
    policy = eamarl.Policy.load(run, env_fn=Pick)
    act = policy.act({a: np.array([0.5, -0.5], np.float32) for a in ["p0", "p1"]}, greedy=True)
    assert act == {"p0": 2, "p1": 2}


def test_a_team_learner_refuses_a_competitive_team(tmp_path):
    """competitive=[team] says the team's agents compete: QMIX refuses it with one line naming
    the key, MADDPG trains it; a name that is not a team is refused."""
    with pytest.raises(ValueError, match=r"algo\.kind.*qmix trains team agents on its summed "
                                         r"reward, but its agents compete"):
        eamarl.train(Pick, {"algo.kind": "qmix"}, run_dir=tmp_path / "q", competitive=["agents"],
                     max_steps=4, episodes=2, progress=False)
    assert not (tmp_path / "q" / "metrics.csv").exists()
    with pytest.raises(ValueError, match=r"competitive: \"players\" is not a team \(the teams "
                                         r"are agents\)"):
        eamarl.train(Pick, {"algo.kind": "maddpg"}, run_dir=tmp_path / "n",
                     competitive=["players"], max_steps=4, episodes=2, progress=False)
    s = eamarl.train(Pick, {"algo.kind": "maddpg", "algo.warmup": 4}, run_dir=tmp_path / "m",
                     competitive=["agents"], max_steps=4, episodes=2, progress=False)
    assert s["status"] == "finished"


def scalars(run_dir):
    """Every scalar of a run's TensorBoard events, read by TensorBoard's own reader: tag ->
    [(step, value)], without the wall-clock tags (a rerun changes them)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    acc.Reload()
    return {t: [(e.step, e.value) for e in acc.Scalars(t)]
            for t in acc.Tags()["scalars"] if not t.endswith("/wall_s")}


def csv_scalars(path, prefix):
    """A CSV's columns as TensorBoard should show them: prefix/column -> [(episode, f32)]."""
    out = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            for k, v in r.items():
                if k not in ("episode", "wall_s") and v != "":
                    out.setdefault(f"{prefix}/{k}", []).append(
                        (int(r["episode"]), float(np.float32(float(v)))))
    return out


def test_tensorboard_events_are_the_csvs_across_a_resume(tmp_path):
    """`train.tensorboard = true`: TensorBoard's own reader finds every metrics.csv column as
    train/<column> and every eval.csv column as eval/<column>, at the rows' episodes with the
    rows' values; a run stopped at 20 and resumed to 40 has the uninterrupted run's curves."""
    cfg = {"algo.warmup": 100, "algo.batch_size": 32, "train.log_every": 10,
           "train.save_every": 20, "train.eval_every": 10, "train.eval_episodes": 2,
           "train.tensorboard": True}
    kw = dict(groups=[["a0", "a1"]], max_steps=10, seed=3, progress=False)
    eamarl.train(Reach, cfg, run_dir=tmp_path / "whole", episodes=40, **kw)
    eamarl.train(Reach, cfg, run_dir=tmp_path / "part", episodes=20, **kw)
    eamarl.train(Reach, run_dir=tmp_path / "part", resume=True, episodes=40, progress=False)
    whole = scalars(tmp_path / "whole")
    expected = {**csv_scalars(tmp_path / "whole" / "metrics.csv", "train"),
                **csv_scalars(tmp_path / "whole" / "eval.csv", "eval")}
    assert whole == expected
    assert [s for s, _ in whole["train/reward"]] == [10, 20, 30, 40]
    assert "train/critic_loss" in whole and "eval/reward_std" in whole
    assert scalars(tmp_path / "part") == whole
    # off by default: no event file
    eamarl.train(Reach, {k: v for k, v in cfg.items() if k != "train.tensorboard"},
                 run_dir=tmp_path / "off", episodes=10, **kw)
    assert not any("tfevents" in p.name for p in (tmp_path / "off").iterdir())


def test_training_reuses_freed_tensor_memory(tmp_path):
    """The extension's Rust heap is mimalloc's, which keeps freed memory for reuse: with glibc's
    malloc every update round's tensors (above its 128 KiB mmap threshold) were mapped afresh and
    faulted in page by page, on a worker thread whose arena also unmaps its heaps as they empty.
    python/benchmarks/train_memory.py counts them in a fresh process (they depend on what the
    process allocated before): 300 episodes of spread (56 update rounds) took 226,000-406,000
    minor page faults that way and about 9,000 this way."""
    script = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "train_memory.py")
    out = subprocess.run([sys.executable, script, "--episodes", "300", "--runs-dir", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["update_rounds"] >= 50, got
    assert got["page_faults"] < 50_000, got


class Grid(Reach):
    """Reach whose agents see their target inside a (2, 3, 2) Box, as an image-like
    observation: a grid of zeros with the target at [1, 2, 0] (`shape` can be changed)."""

    def __init__(self, n=2, shape=(2, 3, 2)):
        super().__init__(n)
        self.shape = shape

    def observation_space(self, agent):
        return gymnasium.spaces.Box(-1.5, 1.5, self.shape, np.float32)

    def _obs(self):
        t = super()._obs()
        out = {}
        for a, v in t.items():
            g = np.zeros(self.shape, np.float32)
            g[(1, 2, 0) if self.shape == (2, 3, 2) else (0,) * len(self.shape)] = v[0]
            out[a] = g
        return out


def test_multi_dimensional_box_observations_train_without_a_wrapper(tmp_path):
    """A (2, 3, 2) Box observation is flattened row-major inside train, evaluate and Policy;
    the run records the shapes, and an env whose shapes differ is refused by evaluate."""
    run = tmp_path / "grid"
    cfg = {"algo.hidden": 32, "algo.batch_size": 64, "algo.warmup": 100, "algo.train_every": 10,
           "algo.ea.times": 1, "train.log_every": 10, "train.save_every": 20}
    s = eamarl.train(Grid, cfg, run_dir=run, groups=[["a0", "a1"]], max_steps=10, episodes=40,
                     seed=2, progress=False)
    assert s["status"] == "finished"
    recorded = tomllib.loads((run / "config.toml").read_text())["env"]["python"]["obs_shapes"]
    assert recorded == {"a0": [2, 3, 2], "a1": [2, 3, 2]}, recorded
    report = eamarl.evaluate(run, env_fn=Grid, episodes=4, seed=1)
    assert np.isfinite(reward(report))
    # the policy takes the env's own shapes, and reads them as the run flattened them
    policy = eamarl.Policy.load(run, env_fn=Grid)
    env = Grid()
    obs, _ = env.reset(seed=3)
    act = policy.act(obs, greedy=True)
    flat = policy.act({a: o.ravel() for a, o in obs.items()}, greedy=True)
    assert all(np.array_equal(act[a], flat[a]) for a in env.agents)
    assert all(env.action_space(a).contains(act[a]) for a in env.agents)
    # the same 12 values in another shape are another env
    with pytest.raises(ValueError, match=r"the run recorded .*obs_shapes"):
        eamarl.evaluate(run, env_fn=functools.partial(Grid, shape=(3, 2, 2)), episodes=2)



def test_train_makes_its_env_once_for_the_spec_and_once_to_train_on(tmp_path):
    """eamarl.train records the shapes it flattens from the env it makes for the run's spec:
    it makes no extra env to probe them (a constructor may be slow, or hold a resource)."""
    made = []

    def make():
        made.append(1)
        return Grid()

    cfg = {"algo.hidden": 16, "algo.batch_size": 32, "algo.warmup": 50, "train.log_every": 10}
    s = eamarl.train(make, cfg, run_dir=tmp_path / "once", max_steps=5, episodes=20, seed=1,
                     progress=False)
    assert s["status"] == "finished"
    assert len(made) == 2, made
    recorded = tomllib.loads((tmp_path / "once" / "config.toml").read_text())
    assert recorded["env"]["python"]["obs_shapes"] == {"a0": [2, 3, 2], "a1": [2, 3, 2]}


def test_a_constructor_whose_envs_differ_in_shape_is_refused(tmp_path):
    """The envs a run makes after its first must flatten the same shapes as the first."""
    shapes = iter([(2, 3, 2)] + [(3, 2, 2)] * 10)
    with pytest.raises(ValueError, match=r"first env's were .*the constructor makes different"):
        eamarl.train(lambda: Grid(shape=next(shapes)), {"algo.warmup": 50},
                     run_dir=tmp_path / "differ", max_steps=5, episodes=5, seed=1,
                     progress=False)

class Logged(Reach):
    """Reach that keeps agent a0's (target, action) at every step (class-wide, in order)."""

    seen: list = []

    def step(self, actions):
        Logged.seen.append((float(self.targets["a0"][0]), float(actions["a0"][0])))
        return super().step(actions)


def residual_std(pairs):
    """How far the actions are from a smooth function of the targets (a cubic fit)."""
    t, a = np.array(pairs).T
    return float((a - np.polyval(np.polyfit(t, a, 3), t)).std())


def test_td3_style_preset_trains_a_box_env_with_uniform_warmup(tmp_path):
    """configs/python/td3_style.toml as a user starts from it: one update per step, twin
    critics, uniform actions in the env's Box(-2, 2) until the buffer is warm."""
    preset = os.path.join(os.path.dirname(__file__), "..", "..", "configs", "python",
                          "td3_style.toml")
    Logged.seen = []
    run = tmp_path / "td3"
    s = eamarl.train(Logged, preset, run_dir=run, max_steps=10, episodes=60, seed=4,
                     set={"algo.warmup": 150, "algo.hidden": 32, "algo.batch_size": 64,
                          "train.log_every": 10, "train.save_every": 30}, progress=False)
    assert s["status"] == "finished"
    text = (run / "config.toml").read_text()
    for line in ('kind = "matd3"', "train_every = 1", 'warmup_actions = "uniform"',
                 "gamma = 0.99", "tau = 0.005"):
        assert line in text, line
    warm, later = Logged.seen[:150], Logged.seen[150:]
    actions = np.array([a for _, a in warm])
    # uniform over [-2, 2], whatever the target: spread out (std 4/sqrt(12) = 1.15), both ends
    assert residual_std(warm) > 0.9 and actions.min() < -1.7 and actions.max() > 1.7, warm
    # one update per step after the warm-up: the learner column is filled
    assert len(later) == 60 * 5 - 150 and rows(run)[-1]["critic_loss"] != ""
    # the default keeps the paper's behaviour: the untrained policy acts during the warm-up, a
    # function of the target plus its exploration noise (sigma 0.1 of the half-range: 0.2)
    Logged.seen = []
    eamarl.train(Logged, {"algo.warmup": 150, "algo.hidden": 32, "algo.batch_size": 64},
                 run_dir=tmp_path / "policy", max_steps=10, episodes=30, seed=4, progress=False)
    assert residual_std(Logged.seen[:150]) < 0.4
