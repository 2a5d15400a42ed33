"""eamarl from Python: its MPE-exact worlds as PettingZoo environments (`eamarl.mpe`,
`eamarl.uav_mbs`), a batched `eamarl.mpe.VecEnv`, and trained policies (`eamarl.Policy`)."""

from eamarl._eamarl import __version__
from eamarl.policy import Policy

__all__ = ["Policy", "__version__"]
