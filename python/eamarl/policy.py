"""Trained eamarl policies from Python: `Policy.load(run_dir)` and `.act(observations)`."""

from __future__ import annotations

import numpy as np

from eamarl._eamarl import Policy as _Policy
from eamarl._eamarl import Worlds
from eamarl._env import ParallelWorld


class Policy:
    """The actors of a trained run (any run folder `eamarl train` made), from its `latest` or
    `best` checkpoint (or a checkpoint folder's name), on the run's device.

    `act(observations, greedy=True)` takes a PettingZoo observations dict (every agent of the
    run, as float arrays) and returns the actions dict: for eamarl's own worlds (`env()`,
    `continuous` Box actions) the soft action vectors the run trained with (the softmax of
    each action segment's logits when greedy, a Gumbel-softmax sample otherwise); with
    `discrete=True`, the index of each agent's most likely action (movement, then comm word,
    combined as mpe2's `Discrete(n)` decodes them). For a run trained on a Python env
    (`eamarl.train`), `act` returns that env's actions: the Discrete index (MultiDiscrete
    indices) of each agent's largest soft entry, Box actions scaled to the bounds (with the
    clipped Gaussian exploration noise unless greedy).
    """

    def __init__(self, inner: _Policy):
        self._p = inner
        self.agents = list(inner.agent_names)
        self.checkpoint = inner.checkpoint
        self.trained_episodes = inner.trained_episodes
        self.run_dir = inner.run_dir
        self._obs_at = np.cumsum([0, *inner.obs_dims])
        self._segments = [list(s) for s in inner.act_segments]
        self._act_at = np.cumsum([0, *inner.act_dims])

    @classmethod
    def load(cls, run_dir, checkpoint: str = "latest", seed: int = 0, env_fn=None,
             trust_env: bool = False) -> "Policy":
        """`seed` seeds the noise of non-greedy actions (as `eamarl eval --seed`). A run on a
        Python env makes its env once to read the action spaces: with `env_fn`, or with
        `trust_env=True` from the import path its folder records (which runs that code)."""
        return cls(_Policy.load(str(run_dir), checkpoint, int(seed), env_fn, bool(trust_env)))

    def act(self, observations: dict, greedy: bool = True, discrete: bool = False) -> dict:
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(f"observations: missing agents {missing} (the run has {self.agents})")
        flat = np.concatenate([np.asarray(observations[a], dtype=np.float64).ravel()
                               for a in self.agents])
        soft = self._p.act(flat, bool(greedy))
        if self._p.python_env:
            return self._p.env_actions(soft)
        out = {}
        for i, a in enumerate(self.agents):
            x = soft[self._act_at[i]:self._act_at[i + 1]]
            if not discrete:
                out[a] = x
                continue
            index, radix, at = 0, 1, 0
            for seg in self._segments[i]:
                index += int(np.argmax(x[at:at + seg])) * radix
                radix *= seg
                at += seg
            out[a] = index
        return out

    def env(self, render_mode: str | None = None) -> ParallelWorld:
        if self._p.python_env:
            raise ValueError(f"{self.run_dir} trained on a Python env: make it with its own "
                             "constructor")
        """The run's own world as a PettingZoo parallel env (its scenario, parameters and
        physics; Box actions taking `act`'s soft vectors): what `eamarl eval` evaluates on."""
        worlds = Worlds.from_run(self.run_dir, 0)
        return ParallelWorld(f"run {self.run_dir}", {}, True, render_mode, worlds=worlds)
