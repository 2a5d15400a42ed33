"""eamarl's simple_spread_v3 (cooperative navigation): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module(
    "simple_spread_v3",
    {"N": 3, "local_ratio": 0.5, "max_cycles": 25, "terminate_on_success": False,
     "num_agent_neighbors": None, "num_landmark_neighbors": None},
    {"curriculum": False},
)
raw_env = env
