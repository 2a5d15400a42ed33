"""eamarl's simple_reference_v3 (cooperative reference): mpe2 1.1.1's arguments and behaviour."""

from eamarl._env import make_module

parallel_env, env = make_module("simple_reference_v3", {"local_ratio": 0.5, "max_cycles": 25})
raw_env = env
