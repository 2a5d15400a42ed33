"""eamarl's simple_speaker_listener_v4 (cooperative communication): mpe2 1.1.1's arguments and behaviour."""

import numpy as np

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's: the (shared) reward, −‖listener − goal‖²."""
    return np.float64(v[0])


parallel_env, env = make_module("simple_speaker_listener_v4", {"max_cycles": 25},
                                _benchmark)
raw_env = env
