"""eamarl's collect_treasure_v1 (collectors carry treasures to deposits): mpe2 1.1.1's arguments
and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module(
    "collect_treasure_v1",
    {"num_collectors": 6, "num_deposits": 2, "num_treasures": 6, "max_cycles": 25}, {}
)
raw_env = env
