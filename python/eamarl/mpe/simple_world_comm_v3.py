"""eamarl's simple_world_comm_v3 (predator-prey with a leader, food and forests): mpe2 1.1.1's
arguments and behaviour."""

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's: the good agents a predator touches (0 for a good agent)."""
    return int(v[0])


parallel_env, env = make_module(
    "simple_world_comm_v3",
    {"num_good": 2, "num_adversaries": 4, "num_obstacles": 1, "num_food": 2, "max_cycles": 25,
     "num_forests": 2},
    _benchmark,
)
raw_env = env
