"""eamarl's MPE worlds with mpe2 1.1.1's API: `simple_spread_v3`, `simple_tag_v3`,
`simple_world_comm_v3`, `simple_adversary_v3` (each with `parallel_env(...)` and `env(...)`),
and `VecEnv` for many worlds per call."""

from eamarl.mpe import simple_adversary_v3, simple_spread_v3, simple_tag_v3, simple_world_comm_v3
from eamarl.mpe._vec import VecEnv

__all__ = ["simple_adversary_v3", "simple_spread_v3", "simple_tag_v3", "simple_world_comm_v3",
           "VecEnv"]
