"""eamarl's simple_adversary_v3 (physical deception): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module(
    "simple_adversary_v3",
    {"N": 2, "max_cycles": 25, "num_agent_neighbors": None, "num_landmark_neighbors": None},
    {},
)
raw_env = env
