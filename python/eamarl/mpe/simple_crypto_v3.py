"""eamarl's simple_crypto_v3 (covert communication): mpe2 1.1.1's arguments and behaviour."""

import numpy as np

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's (the agent's word, the goal's colour), two arrays of the 4 channels; the word
    keeps the dtype of the action that said it (float32 from a float32 continuous action)."""
    half = len(v) // 2
    word = np.array(v[:half], dtype=np.float32 if narrow else np.float64)
    return (word, np.array(v[half:], dtype=np.float64))


parallel_env, env = make_module("simple_crypto_v3", {"max_cycles": 25}, _benchmark)
raw_env = env
