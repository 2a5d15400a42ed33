"""eamarl's collect_treasure_v1 (collectors carry treasures to deposits): mpe2 1.1.1's arguments
and behaviour."""

import math

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """mpe2's: a collector's held type (None: empty-handed) or a deposit's carriers of its type,
    then the treasures in the world."""
    first = None if math.isnan(v[0]) else int(v[0])
    return (first, int(v[1]))


parallel_env, env = make_module(
    "collect_treasure_v1",
    {"num_collectors": 6, "num_deposits": 2, "num_treasures": 6, "max_cycles": 25},
    _benchmark,
)
raw_env = env
