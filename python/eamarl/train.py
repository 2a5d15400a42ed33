"""Bring your own environment: `eamarl.train(env_fn, ...)` trains eamarl's Rust trainer (MADDPG,
DDPG, MATD3, PER, EA) on any PettingZoo ParallelEnv, stepped through Python callbacks, into a
normal eamarl run folder; `eamarl.evaluate(run_dir)` is `eamarl eval` for such a run."""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import warnings
from pathlib import Path

from eamarl import _eamarl

def _toml(v) -> str:
    """A Python value as a TOML literal (for `set=` overrides)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(str(k))} = {_toml(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"{v!r}: eamarl's config takes numbers, strings, bools, lists and dicts")


def _overrides(config, set) -> list[str]:
    out = []
    for table in (config if isinstance(config, dict) else {}, set or {}):
        for k, v in table.items():
            out.append(f"{k}={_toml(v)}")
    return out


def _factory(env_fn, env_kwargs: dict) -> tuple[str, dict]:
    """The import path recorded for `env_fn` (a module-level function or class, or a
    `functools.partial` of one, whose keywords join `env_kwargs`)."""
    kwargs = dict(env_kwargs)
    fn = env_fn
    while isinstance(fn, functools.partial):
        if fn.args:
            raise ValueError("env_fn: a functools.partial with positional arguments cannot be "
                             "recorded; give keyword arguments (env_kwargs=...)")
        kwargs = {**fn.keywords, **kwargs}
        fn = fn.func
    module = getattr(fn, "__module__", None)
    name = getattr(fn, "__qualname__", None) or getattr(fn, "__name__", None)
    if not module or not name:
        raise ValueError(f"env_fn {env_fn!r}: not a function or class (no __module__/__qualname__)")
    if "<" in name:
        # made by a factory (PettingZoo's parallel_wrapper_fn, a lambda): record a module-level
        # name bound to it, the shortest module path first (mpe2.simple_spread_v3:parallel_env)
        found = sorted((len(m), m, k) for m, mod in list(sys.modules.items()) if mod is not None
                       for k, v in list(getattr(mod, "__dict__", {}).items()) if v is fn)
        if found:
            return f"{found[0][1]}:{found[0][2]}", kwargs
        warnings.warn(f"env_fn {env_fn!r} has no import path; to resume or evaluate this run, "
                      "pass env_fn= again", stacklevel=3)
    return f"{module}:{name}", kwargs


def _max_steps(env_fn, kwargs: dict) -> int:
    """The env's own episode length: its `max_cycles` (MPE, most PettingZoo envs)."""
    if isinstance(kwargs.get("max_cycles"), int):
        return kwargs["max_cycles"]
    env = env_fn(**kwargs)
    try:
        for obj in (env, getattr(env, "unwrapped", None), getattr(env, "aec_env", None)):
            n = getattr(obj, "max_cycles", None) if obj is not None else None
            if isinstance(n, int) and n > 0:
                return n
    finally:
        env.close()
    raise ValueError("max_steps: the env has no max_cycles to read the episode length from; "
                     "pass max_steps= (eamarl ends an episode there if the env has not)")


def _example_budget(episodes, new=True):
    """Episodes under EAMARL_EXAMPLE_EPISODES = K (the manual's tested examples set it, as for
    the CLI): at most K, and K where a new run gives none. Unset: `episodes` as given."""
    k = os.environ.get("EAMARL_EXAMPLE_EPISODES", "")
    if not k.isdigit() or int(k) == 0 or (episodes is None and not new):
        return episodes
    return int(k) if episodes is None else min(int(episodes), int(k))


def train(env_fn=None, config=None, *, run_dir, groups=None, teams=None, competitive=None,
          env_kwargs=None, max_steps=None, seed=None, episodes=None, device=None, threads=None, set=None,
          resume=False, force=False, progress=True, trust_env=False) -> dict:
    """Train eamarl on a PettingZoo ParallelEnv made by `env_fn(**env_kwargs)`.

    - `config`: an eamarl TOML config file (its `[env]` is replaced by this env) or a dict of
      dotted overrides (`{"algo.ea.times": 3}`); `set`: more overrides on top.
    - `groups`: lists of agent names the user declares interchangeable (same spaces, same role):
      EA's shuffle permutes only within them, and EA refuses to run without one of two or more.
    - `teams`: `{team: [agents]}`, each team may get its own learner (`[teams.<team>]` in the
      config); default one team, `agents`.
    - `competitive`: the teams whose agents compete with each other (two players of a game in
      the one default team): PettingZoo does not say, so you do. QMIX and VDN, which train a
      team on its summed reward, refuse them; per-agent learners take them.
    - Observations are `Box`es of any shape (an image, a grid: flattened row-major, numpy's C
      order, the shapes recorded in the run's `[env.python] obs_shapes`; `Policy.act` takes the
      env's own shapes); actions `Discrete` / `MultiDiscrete` (Gumbel-softmax,
      the env gets the argmax) or bounded `Box` (tanh scaled to the bounds, clipped Gaussian
      exploration of σ = `algo.action_noise`).
    - `run_dir`: the run folder (`runs/my-run`); `resume=True` continues it (from its config)
      on the env `env_fn` makes, or with `trust_env=True` on the constructor the run folder
      records (`[env.python] factory`): importing it runs whatever code the folder names, so
      trust only runs you made or whose maker you trust (README, "Sharing runs").

    Returns the run's summary (what `summary.json` holds). A Ctrl-C stops at the next episode
    boundary with a checkpoint and raises KeyboardInterrupt; an exception of the env is raised
    as itself once the run has stopped."""
    run_dir = os.fspath(run_dir)
    episodes = _example_budget(episodes, new=not resume)
    if resume:
        text = _eamarl.train(env_fn, None, None, [], run_dir, True, False, bool(progress),
                             seed, episodes, device, threads, bool(trust_env))
        return json.loads(text)
    if env_fn is None or not callable(env_fn):
        raise TypeError("env_fn: give the env's constructor (e.g. mpe2.simple_spread_v3.parallel_env)")
    factory, kwargs = _factory(env_fn, env_kwargs or {})
    for k, v in kwargs.items():
        if v is None:
            raise ValueError(f"env_kwargs: {k}=None cannot be recorded in the run's config; "
                             "leave it out to get the env's default")
    if max_steps is None:
        max_steps = _max_steps(env_fn, env_kwargs or {})
    python = {"factory": factory, "kwargs": kwargs}
    if groups is not None:
        python["groups"] = [[str(a) for a in g] for g in groups]
    if teams is not None:
        python["teams"] = {str(t): [str(a) for a in m] for t, m in teams.items()}
    if competitive is not None:
        python["competitive"] = [str(t) for t in competitive]
    env = {"scenario": "python", "max_steps": int(max_steps), "python": python}
    base = None if config is None or isinstance(config, dict) else os.fspath(config)
    text = _eamarl.train(env_fn, json.dumps(env), base, _overrides(config, set), run_dir,
                         False, bool(force), bool(progress), seed, episodes, device, threads)
    return json.loads(text)


def evaluate(run_dir, *, env_fn=None, checkpoint: str = "latest", episodes: int = 100,
             seed: int = 0, greedy: bool = True, trust_env: bool = False) -> dict:
    """`eamarl eval` of a run (a Python-env run's env made by `env_fn`, or with
    `trust_env=True` by its recorded import path): the report as a dict, `metrics` a list of
    {name, mean, std}."""
    episodes = _example_budget(episodes)
    text = _eamarl.evaluate(os.fspath(run_dir), env_fn, checkpoint, int(episodes), int(seed),
                            bool(greedy), bool(trust_env))
    return json.loads(text)


def metrics_csv(run_dir) -> list[dict]:
    """A run's metrics.csv as a list of rows (column → float; an empty cell is NaN)."""
    return _read_csv(Path(run_dir) / "metrics.csv")


def eval_csv(run_dir) -> list[dict]:
    """A run's eval.csv (evaluation while training, `train.eval_every`) as a list of rows:
    episode, step, wall_s, each metric's mean and its `<metric>_std` over the episodes."""
    return _read_csv(Path(run_dir) / "eval.csv")


def _read_csv(path) -> list[dict]:
    import csv
    with open(path, newline="") as f:
        return [{k: float(v) if v != "" else math.nan for k, v in row.items()}
                for row in csv.DictReader(f)]
