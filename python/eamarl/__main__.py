"""`python -m eamarl`: what the `eamarl` CLI cannot do for a run trained on a Python env
(`eamarl.train`): evaluate it and resume it, the env made from the run's recorded import path.

    python -m eamarl eval RUN (--env MODULE:FUNCTION | --trust-env) [--episodes 100] [--seed 0]
                         [--greedy] [--checkpoint latest] [--json]
    python -m eamarl train --resume RUN (--env MODULE:FUNCTION | --trust-env) [--episodes N]
                         [--device D] [--threads T] [--quiet]

A run folder is data: its recorded constructor is imported only with your consent, `--env`
naming the constructor you expect (it must match what the run records) or `--trust-env`.
`eamarl eval --run RUN` and `eamarl train --resume RUN` hand such a run to this module.
"""

from __future__ import annotations

import argparse
import json
import sys

import eamarl
from eamarl import _eamarl


def _table(r: dict) -> str:
    lines = [f"run {r['run']}  policy {r['policy']}  checkpoint {r['checkpoint']} "
             f"({r['trained_episodes']} training episodes)  {r['episodes']} episodes, seed "
             f"{r['seed']}, {'greedy' if r['greedy'] else 'stochastic'} actions",
             f"{'metric':<20} {'mean':>14} {'std':>14}"]
    lines += [f"{m['name']:<20} {m['mean']:>14.6f} {m['std']:>14.6f}" for m in r["metrics"]]
    return "\n".join(lines)


def _consent(run: str, env: str | None, trust: bool) -> bool:
    """Whether the user consents to importing the run's recorded constructor: `--trust-env`, or
    `--env` naming exactly what the run records (a mismatch is a ValueError)."""
    if env is not None:
        recorded = _eamarl.recorded_env(run)
        if recorded is None:
            raise ValueError(f"--env {env}: {run} is a run on one of eamarl's worlds, not on a "
                             "Python env")
        if env != recorded:
            raise ValueError(f"--env {env}: {run} records its env as {recorded!r}; nothing was "
                             "imported")
        return True
    return trust


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m eamarl", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("eval", help="evaluate a run's checkpoint (as `eamarl eval`)")
    e.add_argument("run")
    e.add_argument("--checkpoint", default="latest", help="latest, best or a checkpoint folder")
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--greedy", action="store_true",
                   help="act without exploration noise (default: sampled actions, as eamarl eval)")
    e.add_argument("--json", action="store_true")
    t = sub.add_parser("train", help="continue a run (as `eamarl train --resume`)")
    t.add_argument("--resume", required=True, metavar="RUN")
    t.add_argument("--episodes", type=int, help="train until this many episodes")
    t.add_argument("--device", help="train on this device instead of the run's")
    t.add_argument("--threads", type=int, help="compute threads")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    for q in (e, t):
        q.add_argument("--env", metavar="MODULE:FUNCTION",
                       help="the env constructor you expect the run to record (consent to import it)")
        q.add_argument("--trust-env", action="store_true",
                       help="import and call whatever constructor the run records")
    a = p.parse_args(argv)
    try:
        run = a.run if a.command == "eval" else a.resume
        trust = _consent(run, a.env, a.trust_env)
        if a.command == "eval":
            r = eamarl.evaluate(a.run, checkpoint=a.checkpoint, episodes=a.episodes, seed=a.seed,
                                greedy=a.greedy, trust_env=trust)
            print(json.dumps(r, indent=2) if a.json else _table(r))
        else:
            s = eamarl.train(run_dir=a.resume, resume=True, episodes=a.episodes,
                             device=a.device, threads=a.threads, progress=not a.quiet,
                             trust_env=trust)
            print(f"{a.resume}: {s['status']} at episode {s['episodes']}")
    except KeyboardInterrupt as err:
        print(f"error: {err}", file=sys.stderr)
        return 130
    except (ValueError, OSError, RuntimeError, FloatingPointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2 if isinstance(err, ValueError) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
