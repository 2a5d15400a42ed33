"""eamarl's simple_tag_v3 (predator-prey): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's: the good agents a predator touches (0 for a good agent)."""
    return int(v[0])


parallel_env, env = make_module(
    "simple_tag_v3",
    {"num_good": 1, "num_adversaries": 3, "num_obstacles": 2, "max_cycles": 25,
     "terminate_on_success": False, "num_agent_neighbors": None, "num_landmark_neighbors": None,
     "curriculum": False},
    _benchmark,
)
raw_env = env
