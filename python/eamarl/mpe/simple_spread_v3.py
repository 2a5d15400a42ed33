"""eamarl's simple_spread_v3 (cooperative navigation): mpe2 1.1.1's arguments and behaviour."""

import numpy as np

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's (−D − collisions, collisions, Σ min distances, occupied landmarks)."""
    return (np.float64(v[0]), int(v[1]), np.float64(v[2]), int(v[3]))


parallel_env, env = make_module(
    "simple_spread_v3",
    {"N": 3, "local_ratio": 0.5, "max_cycles": 25, "terminate_on_success": False,
     "num_agent_neighbors": None, "num_landmark_neighbors": None,
     "curriculum": False},
    _benchmark,
)
raw_env = env
