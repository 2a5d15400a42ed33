"""eamarl's simple_v3 (single-agent sanity check): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module("simple_v3", {"max_cycles": 25})
raw_env = env
