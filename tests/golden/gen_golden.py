#!/usr/bin/env python3
"""Generate golden MPE trajectories from the installed `mpe2` package.

Each output file holds one episode of one scenario for one seed: the initial
state after reset, then for every world step the actions that were fed in, the
resulting physical state, every agent's observation (both the float32 vector
the environment returns and the float64 vector before the cast), every reward,
the termination/truncation flags and the scenario's benchmark data.

Floats are written by Python's json module, which uses repr(float), i.e. the
shortest decimal string that round-trips to the same IEEE-754 binary64 value.
float32 observations are widened to float64 first (exact), so parsing the
number as f64 and then casting to f32 gives back the exact float32.

Usage (in a venv with mpe2==1.1.1; from this folder):
    python gen_golden.py                    # writes every JSON file next to this script
    python gen_golden.py --out DIR          # writes them into DIR
    python gen_golden.py --only simple_push # only the files of modules containing the text
"""

from __future__ import annotations

import argparse
import importlib.metadata as md
import json
import os
import sys
import warnings

import numpy as np

STEPS = 25
ACTION_SEED_OFFSET = 1000  # action stream seed = ACTION_SEED_OFFSET + env seed

SPREAD_KW = dict(
    N=3,
    local_ratio=0.5,
    max_cycles=25,
    continuous_actions=True,
    benchmark_data=True,
)
WORLD_COMM_KW = dict(
    num_good=2,
    num_adversaries=4,
    num_obstacles=1,
    num_food=2,
    max_cycles=25,
    num_forests=2,
    continuous_actions=True,
    benchmark_data=True,
)
TAG_KW = dict(num_good=1, num_adversaries=3, num_obstacles=2, max_cycles=25,
              continuous_actions=True, benchmark_data=True)
ADV_KW = dict(N=2, max_cycles=25, continuous_actions=True, benchmark_data=True)
# the scenarios without constructor arguments of their own
PLAIN_KW = dict(max_cycles=25, continuous_actions=True, benchmark_data=True)

# (module, kwargs, seeds, file name infix): what tests/golden/ holds (README.md, "Files")
JOBS = [
    ("simple_spread_v3", SPREAD_KW, [0, 10, 48], ""),
    ("simple_spread_v3", dict(SPREAD_KW, N=5), [7], "_N5"),
    ("simple_world_comm_v3", WORLD_COMM_KW, [5, 36], ""),
    ("simple_world_comm_v3", dict(WORLD_COMM_KW, num_good=3, num_forests=1), [3],
     "_good3_forest1"),
    ("simple_tag_v3", TAG_KW, [28, 39], ""),
    ("simple_tag_v3", dict(TAG_KW, curriculum=True), [28], "_curriculum"),
    ("simple_spread_v3", dict(SPREAD_KW, curriculum=True), [10], "_curriculum"),
    ("simple_adversary_v3", ADV_KW, [0, 7], ""),
    ("simple_v3", PLAIN_KW, [0, 3], ""),
    ("simple_push_v3", PLAIN_KW, [0, 1, 6], ""),
    ("simple_reference_v3", dict(PLAIN_KW, local_ratio=0.5), [0, 2], ""),
    ("simple_reference_v3", dict(PLAIN_KW, local_ratio=0.25), [5], "_lr025"),
    ("simple_speaker_listener_v4", PLAIN_KW, [0, 4, 9], ""),
    ("simple_crypto_v3", PLAIN_KW, [0, 1, 2, 3], ""),
    ("simple_formation_v1", dict(PLAIN_KW, N=4), [0, 1, 2], ""),
    ("simple_formation_v1", dict(PLAIN_KW, N=3, terminate_on_success=True), [5], "_N3_tos"),
    ("simple_line_v1", dict(PLAIN_KW, N=4), [0, 1, 2], ""),
    ("simple_line_v1", dict(PLAIN_KW, N=6, terminate_on_success=True), [3], "_N6_tos"),
    ("collect_treasure_v1", PLAIN_KW, [0, 1, 2], ""),
    ("collect_treasure_v1",
     dict(PLAIN_KW, num_collectors=3, num_deposits=3, num_treasures=8), [4], "_c3_d3_t8"),
    ("collect_treasure_v1",
     dict(PLAIN_KW, num_collectors=4, num_deposits=1, num_treasures=2), [6], "_c4_d1_t2"),
]


def fl(x) -> float:
    return float(x)


def vec(a) -> list[float]:
    return [float(v) for v in np.asarray(a, dtype=np.float64).ravel()]


def to_jsonable(x):
    """Benchmark data may be tuples of numpy scalars / ints / arrays."""
    if isinstance(x, np.ndarray):
        return [to_jsonable(v) for v in x.tolist()]
    if isinstance(x, (tuple, list)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x)
    if isinstance(x, dict):
        return {k: to_jsonable(v) for k, v in x.items()}
    return x


def landmark_kind(world, lm) -> str:
    if lm in getattr(world, "food", []):
        return "food"
    if lm in getattr(world, "forests", []):
        return "forest"
    return "landmark"


def snapshot(world) -> dict:
    return {
        "agents": [
            {
                "name": a.name,
                "p_pos": vec(a.state.p_pos),
                "p_vel": vec(a.state.p_vel),
                "c": vec(a.state.c),
            }
            for a in world.agents
        ],
        "landmarks": [
            {"name": lm.name, "p_pos": vec(lm.state.p_pos)} for lm in world.landmarks
        ],
    }


def overlaps(world) -> dict:
    """Pairs whose centre distance is below the sum of radii (the scenarios'
    is_collision test), evaluated on the post-step state."""

    def hit(e1, e2) -> bool:
        d = e1.state.p_pos - e2.state.p_pos
        return bool(np.sqrt(np.sum(np.square(d))) < e1.size + e2.size)

    ags, lms = world.agents, world.landmarks
    return {
        "agent_agent": [
            [i, j]
            for i in range(len(ags))
            for j in range(i + 1, len(ags))
            if hit(ags[i], ags[j])
        ],
        "agent_landmark": [
            [i, k] for i in range(len(ags)) for k in range(len(lms)) if hit(ags[i], lms[k])
        ],
    }


def static_props(world) -> dict:
    def opt(v):
        return None if v is None else float(v)

    return {
        "world": {
            "dim_p": int(world.dim_p),
            "dim_c": int(world.dim_c),
            "dt": fl(world.dt),
            "damping": fl(world.damping),
            "contact_force": fl(world.contact_force),
            "contact_margin": fl(world.contact_margin),
        },
        "agents": [
            {
                "name": a.name,
                "size": fl(a.size),
                "mass": fl(a.mass),
                "accel": opt(a.accel),
                "max_speed": opt(a.max_speed),
                "movable": bool(a.movable),
                "collide": bool(a.collide),
                "silent": bool(a.silent),
                "u_noise": opt(a.u_noise),
                "c_noise": opt(a.c_noise),
                "adversary": bool(getattr(a, "adversary", False)),
                "leader": bool(getattr(a, "leader", False)),
            }
            for a in world.agents
        ],
        "landmarks": [
            {
                "name": lm.name,
                "kind": landmark_kind(world, lm),
                "size": fl(lm.size),
                "movable": bool(lm.movable),
                "collide": bool(lm.collide),
                "max_speed": opt(lm.max_speed),
            }
            for lm in world.landmarks
        ],
    }


def observations(env, raw, obs_dict) -> tuple[dict, dict]:
    world = raw.world
    obs32 = {name: vec(o) for name, o in obs_dict.items()}
    obs64 = {
        a.name: vec(raw.scenario.observation(a, world)) for a in world.agents
    }
    return obs32, obs64


def run_episode(env_name: str, kwargs: dict, seed: int) -> dict:
    module = __import__("mpe2." + env_name, fromlist=["parallel_env"])
    env = module.parallel_env(**kwargs)
    raw = env.unwrapped
    world = raw.world

    obs, infos = env.reset(seed=seed)
    agents = list(env.possible_agents)
    act_rng = np.random.default_rng(ACTION_SEED_OFFSET + seed)

    obs32, obs64 = observations(env, raw, obs)
    out = {
        "schema_version": 1,
        "generator": "gen_golden.py",
        "package": {
            "name": "mpe2",
            "version": md.version("mpe2"),
            "pettingzoo_version": md.version("pettingzoo"),
            "numpy_version": md.version("numpy"),
            "gymnasium_version": md.version("gymnasium"),
            "python_version": sys.version.split()[0],
        },
        "env": {
            "module": "mpe2." + env_name,
            "constructor": "parallel_env",
            "kwargs": kwargs,
            "reset_seed": seed,
        },
        "actions_rng": {
            "description": (
                "numpy.random.default_rng(action_seed); at every step, for each "
                "agent in possible_agents order, rng.random(action_dim) is drawn, "
                "rounded to float32 and widened back to float64; the float64 array "
                "is what was passed to env.step"
            ),
            "action_seed": ACTION_SEED_OFFSET + seed,
        },
        "agent_order": agents,
        "action_dims": {a: int(env.action_space(a).shape[0]) for a in agents},
        "obs_dims": {a: int(env.observation_space(a).shape[0]) for a in agents},
        "static": static_props(world),
        "initial": {
            "state": snapshot(world),
            "obs": obs32,
            "obs_f64": obs64,
        },
        "steps": [],
    }

    for t in range(1, STEPS + 1):
        actions = {}
        for a in agents:
            dim = env.action_space(a).shape[0]
            actions[a] = (
                act_rng.random(dim).astype(np.float32).astype(np.float64)
            )
        obs, rewards, terms, truncs, infos = env.step(actions)
        obs32, obs64 = observations(env, raw, obs)
        step = {
            "t": t,
            "actions": {a: vec(actions[a]) for a in agents},
            "applied_u": {ag.name: vec(ag.action.u) for ag in world.agents},
            "applied_c": {ag.name: vec(ag.action.c) for ag in world.agents},
            "state": snapshot(world),
            "obs": obs32,
            "obs_f64": obs64,
            "rewards": {a: float(rewards[a]) for a in agents},
            "terminations": {a: bool(terms[a]) for a in agents},
            "truncations": {a: bool(truncs[a]) for a in agents},
            "overlaps": overlaps(world),
            "benchmark_data": {
                a: to_jsonable(infos.get(a, {}).get("benchmark_data"))
                for a in agents
            },
        }
        out["steps"].append(step)
        if not env.agents:
            break
    env.close()
    return out


def main() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=here)
    p.add_argument("--only", action="append", default=[],
                   help="write only the files of modules containing this text (repeatable)")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    # float64 actions are not "contained" in the float32 Box, so PettingZoo's
    # ClipOutOfBoundsWrapper warns (and np.clip leaves in-range values as is).
    warnings.filterwarnings("ignore")
    import logging

    logging.disable(logging.WARNING)
    for env_name, kwargs, seeds, infix in JOBS:
        if args.only and not any(o in env_name for o in args.only):
            continue
        for seed in seeds:
            data = run_episode(env_name, kwargs, seed)
            fn = os.path.join(args.out, f"{env_name}{infix}_seed{seed}.json")
            with open(fn, "w") as fp:
                json.dump(data, fp, indent=1)
                fp.write("\n")
            print(f"wrote {fn}: {len(data['steps'])} steps")


if __name__ == "__main__":
    main()
