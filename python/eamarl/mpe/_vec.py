"""`VecEnv`: many of eamarl's worlds stepped per call, numpy arrays in and out."""

from __future__ import annotations

import json

import numpy as np

import eamarl.uav_mbs  # noqa: F401  (registers the scenario)
from eamarl import _env
from eamarl._eamarl import Worlds


class VecEnv:
    """`num_envs` worlds of one scenario (an `eamarl.mpe` module's name such as
    `"simple_spread_v3"`, or `"uav_mbs"`, with that module's
    keyword arguments), stepped together in Rust.

    - `reset(seed=None)` → observations `[num_envs, n_agents, max_obs_dim]` float32. World k is
      reset with `seed + k` (mpe2's seeding, so world k equals `parallel_env(...).reset(seed=seed
      + k)`); `None` continues each world's stream, but the first `reset()` of a new `VecEnv`
      starts its worlds from the constructor's `seed` (world k: `seed + k`), as the README's
      example reads. Agents whose observation is shorter than
      the longest are zero-padded (`obs_dims` gives each agent's length).
    - `step(actions)`: discrete, an integer array `[num_envs, n_agents]`; continuous, a float32
      or float64 array `[num_envs, n_agents, max_act_dim]` (zero-padded like observations,
      clipped to [0, 1] as mpe2's wrapper clips). Returns `(observations, rewards [num_envs,
      n_agents] float64, terminations, truncations)`, the last two `[num_envs, n_agents]` bool.
    - **Autoreset**: a world whose episode a step ends (truncated after `max_cycles` steps, or
      terminated: `terminate_on_success`) starts its next episode at once, continuing its reset stream; the observations returned for it are the
      new episode's first, its episode's last are in `final_observations` (same shape, rows of
      other worlds unchanged since their last truncation).
    """

    def __init__(self, scenario: str, num_envs: int, seed: int = 0, **kwargs):
        if scenario not in _env.SCENARIOS:
            raise ValueError(f"unknown scenario {scenario!r} (one of {sorted(_env.SCENARIOS)})")
        if kwargs.get("render_mode") is not None:
            raise ValueError("VecEnv does not render; use parallel_env(render_mode='rgb_array')")
        if kwargs.get("benchmark_data"):
            raise ValueError("VecEnv returns no infos, so no benchmark data; use "
                             f"eamarl.mpe.{scenario}.parallel_env(benchmark_data=True)")
        args = _env.scenario_args(scenario, kwargs)
        self.scenario = scenario
        self.continuous_actions = bool(kwargs.get("continuous_actions", False))
        self._w = Worlds(scenario, json.dumps(args), int(num_envs), _env._seed_value(seed),
                         autoreset=True, exp=_env.NUMPY_EXP, dot=_env.NUMPY_DOT)
        # the constructor's seed is the first reset()'s (a first step() starts from it too)
        self._first_seed = _env._seed_value(seed)
        w = self._w
        self.num_envs = w.num_envs
        self.agents = list(w.agent_names)
        self.n_agents = len(self.agents)
        self.obs_dims = list(w.obs_dims)
        self.act_dims = list(w.act_dims)
        self.discrete_sizes = list(w.discrete_sizes)
        self.max_cycles = w.max_steps
        self.groups = [list(g) for g in w.groups]
        self._even_obs = len(set(self.obs_dims)) == 1
        self._even_act = len(set(self.act_dims)) == 1
        self._obs_at = np.cumsum([0, *self.obs_dims])
        self._act_at = np.cumsum([0, *self.act_dims])

    def _shape_obs(self, flat: np.ndarray) -> np.ndarray:
        e = flat.shape[0]
        if self._even_obs:
            return flat.reshape(e, self.n_agents, self.obs_dims[0])
        out = np.zeros((e, self.n_agents, max(self.obs_dims)), dtype=np.float32)
        for i, d in enumerate(self.obs_dims):
            out[:, i, :d] = flat[:, self._obs_at[i]:self._obs_at[i + 1]]
        return out

    def reset(self, seed: int | None = None) -> np.ndarray:
        s = self._first_seed if seed is None else _env._seed_value(seed)
        self._first_seed = None
        return self._shape_obs(self._w.reset(s))

    def step(self, actions):
        self._first_seed = None
        a = np.asarray(actions)
        if self.continuous_actions:
            want = (self.num_envs, self.n_agents, max(self.act_dims))
            if a.shape != want:
                raise ValueError(f"actions: shape {a.shape}, expected {want}")
            if a.dtype != np.float32:
                a = a.astype(np.float64, copy=False)
            a = np.clip(a, 0.0, 1.0).astype(a.dtype, copy=False)
            if self._even_act:
                flat = a.reshape(self.num_envs, -1)
            else:
                flat = np.concatenate([a[:, i, :d] for i, d in enumerate(self.act_dims)], axis=1)
            obs, rew, trunc = self._w.step_continuous(np.ascontiguousarray(flat))
        else:
            want = (self.num_envs, self.n_agents)
            if a.shape != want:
                raise ValueError(f"actions: shape {a.shape}, expected {want}")
            obs, rew, trunc = self._w.step_discrete(np.ascontiguousarray(a, dtype=np.int64))
        truncations = np.repeat(trunc[:, None], self.n_agents, axis=1)
        terminations = np.repeat(self._w.terminated()[:, None], self.n_agents, axis=1)
        return self._shape_obs(obs), rew, terminations, truncations

    @property
    def final_observations(self) -> np.ndarray:
        return self._shape_obs(self._w.final_observations())
