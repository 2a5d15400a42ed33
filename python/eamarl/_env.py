"""PettingZoo environments over eamarl's Rust worlds (`eamarl._eamarl.Worlds`).

`ParallelWorld` is a `pettingzoo.ParallelEnv` that behaves as mpe2 1.1.1's `parallel_env` does:
the same agents in the same order, the same spaces, `reset(seed)` seeding the world's reset
stream exactly as mpe2 (numpy's PCG64 through SeedSequence), float32 observations, float64
rewards, every agent truncated after `max_cycles` steps (then `agents` is empty), continuous
actions clipped to their Box as mpe2's `ClipOutOfBoundsWrapper` does. `env(...)` is the AEC form
(PettingZoo's `parallel_to_aec`).
"""

from __future__ import annotations

import json
import secrets
from typing import Any, Callable

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from eamarl._eamarl import Worlds, atan2_variants, exp_variants, norm_variants


def _numpy_exp() -> str:
    """Which exp and arctan2 the installed numpy computes for float64 ("svml" on AVX-512 CPUs
    with an SVML-linked numpy, "libm" elsewhere), told apart on inputs where the two differ:
    mpe2's boundary penalty calls np.exp, simple_formation's ring np.arctan2, and eamarl
    reproduces whichever this numpy uses."""
    svml = libm = True
    for k in range(4000):
        x = np.float64(k / 1000.0)
        c, s = exp_variants(float(x))
        got = float(np.exp(x))
        svml &= got == s
        libm &= got == c
        y, x = np.float64(np.sin(k) * 2.0), np.float64(np.cos(1.7 * k) * 2.0)
        c, s = atan2_variants(float(y), float(x))
        got = float(np.arctan2(y, x))
        svml &= got == s
        libm &= got == c
    if svml and not libm:
        return "svml"
    if libm:
        return "libm"
    import warnings
    warnings.warn("numpy's exp or arctan2 is neither the C library's nor SVML's: eamarl uses "
                  "the C library's (simple_tag's and simple_world_comm's boundary penalty, "
                  "simple_formation's ring) and may differ from mpe2 in the last bit with this "
                  "numpy")
    return "libm"


NUMPY_EXP = _numpy_exp()


def _numpy_dot() -> str:
    """How the installed numpy's np.linalg.norm sums a 2-vector's dot product (OpenBLAS's
    ddot): "fused" (the second product fused into the first: Intel AVX-512 kernels) or
    "plain" (two rounded products added), told apart on vectors where the two differ:
    simple_formation's, simple_line's and collect_treasure's distances are np.linalg.norm."""
    fused = plain = True
    for k in range(2000):
        x, y = float(np.sin(0.37 * k) * 3.0), float(np.cos(1.3 * k) * 3.0)
        f, p = norm_variants(x, y)
        got = float(np.linalg.norm(np.array([x, y])))
        fused &= got == f
        plain &= got == p
    if plain and not fused:
        return "plain"
    if not fused:
        import warnings
        warnings.warn("numpy's np.linalg.norm sums neither as OpenBLAS's fused nor its plain "
                      "ddot: simple_formation's, simple_line's and collect_treasure's distances "
                      "may differ from mpe2's in the last bit with this numpy")
    return "fused"


NUMPY_DOT = _numpy_dot()


def _seed_value(seed) -> int:
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be a non-negative integer, not {seed!r}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), not {seed}")
    return int(seed)


class ParallelWorld(ParallelEnv):
    """One of eamarl's worlds as a PettingZoo parallel environment."""

    metadata = {"render_modes": ["rgb_array"], "is_parallelizable": True, "render_fps": 10}

    def __init__(self, module: str, kwargs: dict[str, Any], continuous_actions: bool,
                 render_mode: str | None = None, worlds: Worlds | None = None,
                 benchmark_data: bool = False):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        self.render_mode = render_mode
        self.continuous_actions = bool(continuous_actions)
        # mpe2's benchmark_data=True: each step's infos hold the scenario's benchmark data
        self._benchmark = BENCHMARK.get(module) if benchmark_data else None
        self.metadata = dict(self.metadata, name=module)
        if worlds is None:
            # mpe2's constructor draws an unseeded reset; so does this one (from OS entropy)
            worlds = Worlds(module, json.dumps(kwargs), 1, secrets.randbits(64),
                            exp=NUMPY_EXP, dot=NUMPY_DOT)
        self._worlds = worlds
        w = self._worlds
        self.max_cycles = w.max_steps
        self.possible_agents = list(w.agent_names)
        self.agents = self.possible_agents[:]
        self._obs_bounds = np.cumsum([0, *w.obs_dims])
        self._act_bounds = np.cumsum([0, *w.act_dims])
        self.observation_spaces = {
            a: spaces.Box(low=-np.float32(np.inf), high=+np.float32(np.inf), shape=(d,),
                          dtype=np.float32)
            for a, d in zip(self.possible_agents, w.obs_dims)
        }
        if self.continuous_actions:
            self.action_spaces = {a: spaces.Box(low=0, high=1, shape=(d,))
                                  for a, d in zip(self.possible_agents, w.act_dims)}
        else:
            self.action_spaces = {a: spaces.Discrete(n)
                                  for a, n in zip(self.possible_agents, w.discrete_sizes)}
        self.state_space = spaces.Box(low=-np.float32(np.inf), high=+np.float32(np.inf),
                                      shape=(int(self._obs_bounds[-1]),), dtype=np.float32)
        self._obs = None
        self._narrow: dict[str, bool] = {}

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def _split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        b = self._obs_bounds
        return {a: flat[b[i]:b[i + 1]].copy() for i, a in enumerate(self.possible_agents)}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs = self._worlds.reset(None if seed is None else _seed_value(seed))
        self._obs = obs[0]
        self.agents = self.possible_agents[:]
        return self._split(self._obs), {a: {} for a in self.agents}

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("step() after the episode ended: call reset() first")
        missing = [a for a in self.agents if a not in actions]
        unknown = [a for a in actions if a not in self.possible_agents]
        if missing or unknown:
            raise ValueError(f"actions: missing agents {missing}, unknown agents {unknown}")
        if self.continuous_actions:
            parts = []
            for a in self.agents:
                x = np.asarray(actions[a])
                space = self.action_spaces[a]
                if x.shape != space.shape:
                    raise ValueError(f"action of {a}: shape {x.shape}, expected {space.shape}")
                if not space.contains(x):  # as mpe2's ClipOutOfBoundsWrapper
                    x = np.clip(x, space.low, space.high)
                parts.append(x)
            narrow = [p.dtype == np.float32 for p in parts]
            flat = np.concatenate([p.astype(np.float64) for p in parts])[None, :]
            obs, rew, trunc = self._worlds.step_continuous(flat, narrow)
            self._narrow = dict(zip(self.agents, narrow))
        else:
            idx = []
            for a in self.agents:
                x = actions[a]
                if not self.action_spaces[a].contains(x):
                    raise ValueError(f"action of {a}: {x!r} is not in {self.action_spaces[a]}")
                idx.append(int(x))
            obs, rew, trunc = self._worlds.step_discrete(np.asarray([idx], dtype=np.int64))
            self._narrow = {}
        self._obs = obs[0]
        agents = self.agents
        rewards = {a: float(rew[0, i]) for i, a in enumerate(agents)}
        truncated = bool(trunc[0])
        terminated = bool(self._worlds.terminated()[0])
        done = truncated or terminated
        terminations = {a: terminated for a in agents}
        truncations = {a: truncated for a in agents}
        if self._benchmark is None:
            infos = {a: {} for a in agents}
        else:
            values = dict(zip(self.possible_agents, self._worlds.benchmark(0)))
            infos = {a: {"benchmark_data": self._benchmark(a, values[a],
                                                           self._narrow.get(a, False))}
                     for a in agents}
        observations = self._split(self._obs)
        if done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    # mpe2's curriculum API (`env.unwrapped.advance_curriculum()`, `set_curriculum_stage(n)`,
    # `curriculum_stage`), as mpe2 1.1.1 behaves: its BaseScenario's `curriculum_stage`
    # property always reads 0 and discards what is set, so the stage never leaves 0
    @property
    def curriculum_stage(self) -> int:
        """The curriculum stage: 0, as in mpe2 1.1.1 (which never leaves it)."""
        return 0

    def advance_curriculum(self) -> None:
        """A no-op, as in mpe2 1.1.1 (its stage setter discards the stage); says so once."""
        _warn_curriculum()

    def set_curriculum_stage(self, stage: int) -> None:
        """A no-op, as in mpe2 1.1.1 (its stage setter discards the stage); says so once."""
        _warn_curriculum()

    def step_metrics(self) -> dict[str, float]:
        """eamarl's per-step metrics of the scenario after the latest step (what `eamarl
        train` and `eval` fold into episode values: `metric_defs`)."""
        return dict(zip([n for n, _ in self._worlds.metric_defs], self._worlds.step_metrics(0)))

    @property
    def metric_defs(self) -> list[tuple[str, str]]:
        """(name, "mean" | "sum" | "last") of each per-step metric."""
        return list(self._worlds.metric_defs)

    def state(self) -> np.ndarray:
        return self._obs.copy()

    def render(self):
        if self.render_mode is None:
            import gymnasium
            gymnasium.logger.warn("You are calling render method without specifying any render mode.")
            return None
        return self._worlds.render(0, 700)

    def close(self):
        pass


# module name -> its arguments with their defaults (mpe2's constructor's, but the action,
# render and benchmark modes)
SCENARIOS: dict[str, dict[str, Any]] = {}
# module name -> its benchmark data in mpe2's shape, from an agent's flat values
BENCHMARK: dict[str, Callable[[str, list[float], bool], Any]] = {}


def scenario_args(module: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """The world arguments of `module` made with `kwargs` (mpe2's constructor arguments):
    unknown arguments raise."""
    defaults = SCENARIOS[module]
    known = {**defaults, "continuous_actions": False, "render_mode": None,
             "dynamic_rescaling": True, "benchmark_data": False}
    bad = [k for k in kwargs if k not in known]
    if bad:
        raise TypeError(f"{module}: unexpected arguments {bad} (it takes {sorted(known)})")
    return {k: kwargs.get(k, v) for k, v in defaults.items()}


def no_benchmark(agent: str, values: list[float], narrow: bool) -> dict:
    """mpe2's benchmark data of a scenario that has none: `{}`."""
    return {}


_CURRICULUM_WARNED = False


def _warn_curriculum() -> None:
    global _CURRICULUM_WARNED
    if not _CURRICULUM_WARNED:
        import warnings
        warnings.warn("the curriculum stage stays 0: mpe2 1.1.1's BaseScenario.curriculum_stage "
                      "property discards every stage set, and eamarl reproduces mpe2")
        _CURRICULUM_WARNED = True


def make_module(module: str, defaults: dict[str, Any],
                benchmark: Callable[[str, list[float], bool], Any] = no_benchmark):
    """`parallel_env`, `env` and `raw_env` of one mpe2-style module: mpe2's constructor
    arguments with mpe2's defaults. `benchmark(agent, values, narrow)` gives an agent's
    flat benchmark values mpe2's shape (what `benchmark_data=True` puts in each step's infos;
    `narrow`: its latest action was a float32 array, which mpe2 keeps as its comm state)."""

    SCENARIOS[module] = defaults
    BENCHMARK[module] = benchmark

    def parallel_env(**kwargs) -> ParallelWorld:
        args = scenario_args(module, kwargs)
        return ParallelWorld(module, args, kwargs.get("continuous_actions", False),
                             kwargs.get("render_mode"),
                             benchmark_data=bool(kwargs.get("benchmark_data", False)))

    def env(**kwargs):
        return parallel_to_aec(parallel_env(**kwargs))

    parallel_env.__doc__ = f"eamarl's {module} as a PettingZoo ParallelEnv (mpe2's arguments)."
    env.__doc__ = f"eamarl's {module} as a PettingZoo AECEnv (mpe2's arguments)."
    return parallel_env, env
