"""eamarl from Python: its MPE-exact worlds as PettingZoo environments (`eamarl.mpe`,
`eamarl.uav_mbs`), a batched `eamarl.mpe.VecEnv`, its trainer on any PettingZoo ParallelEnv
(`eamarl.train`, `eamarl.evaluate`), and trained policies (`eamarl.Policy`)."""

import os as _os

# ndarray's matrix products keep a thread pool of their own beside the trainer's (see the
# crate's `limit_matmul_threads`): one thread unless the user says otherwise, set before the
# extension first multiplies.
_os.environ.setdefault("MATMUL_NUM_THREADS", "1")

from eamarl._eamarl import __version__  # noqa: E402
from eamarl.policy import Policy  # noqa: E402
from eamarl.train import eval_csv, evaluate, metrics_csv, train  # noqa: E402

__all__ = ["Policy", "eval_csv", "evaluate", "metrics_csv", "train", "__version__"]
