"""eamarl's simple_adversary_v3 (physical deception): mpe2 1.1.1's arguments and behaviour."""

import numpy as np

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's: the adversary's squared distance to the goal; a good agent's to every landmark,
    then to the goal."""
    if agent.startswith("adversary"):
        return np.float64(v[0])
    return tuple(np.float64(x) for x in v)


parallel_env, env = make_module(
    "simple_adversary_v3",
    {"N": 2, "max_cycles": 25, "num_agent_neighbors": None, "num_landmark_neighbors": None},
    _benchmark,
)
raw_env = env
