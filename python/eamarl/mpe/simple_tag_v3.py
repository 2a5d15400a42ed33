"""eamarl's simple_tag_v3 (predator-prey): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module(
    "simple_tag_v3",
    {"num_good": 1, "num_adversaries": 3, "num_obstacles": 2, "max_cycles": 25,
     "terminate_on_success": False, "num_agent_neighbors": None, "num_landmark_neighbors": None},
    {"curriculum": False},
)
raw_env = env
