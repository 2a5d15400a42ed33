"""eamarl's simple_line_v1 (agents in a line): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module(
    "simple_line_v1", {"N": 4, "max_cycles": 25, "terminate_on_success": False}
)
raw_env = env
