"""eamarl's MPE worlds with mpe2 1.1.1's API, one module per mpe2 module (each with
`parallel_env(...)` and `env(...)`, mpe2's constructor arguments), and `VecEnv` for many worlds
per call."""

from eamarl.mpe import (
    collect_treasure_v1,
    simple_adversary_v3,
    simple_crypto_v3,
    simple_formation_v1,
    simple_line_v1,
    simple_push_v3,
    simple_reference_v3,
    simple_speaker_listener_v4,
    simple_spread_v3,
    simple_tag_v3,
    simple_v3,
    simple_world_comm_v3,
)
from eamarl.mpe._vec import VecEnv

__all__ = ["collect_treasure_v1", "simple_adversary_v3", "simple_crypto_v3", "simple_formation_v1", "simple_line_v1",
           "simple_push_v3", "simple_reference_v3",
           "simple_speaker_listener_v4", "simple_spread_v3", "simple_tag_v3", "simple_v3",
           "simple_world_comm_v3", "VecEnv"]
