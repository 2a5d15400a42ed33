"""eamarl from Python: its MPE-exact worlds as PettingZoo environments (`eamarl.mpe`,
`eamarl.uav_mbs`) and a batched `eamarl.mpe.VecEnv`."""

from eamarl._eamarl import __version__

__all__ = ["__version__"]
