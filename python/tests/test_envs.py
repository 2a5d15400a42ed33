"""eamarl's PettingZoo environments: PettingZoo's own checks, and bit for bit against mpe2."""

import importlib

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test

import eamarl.mpe
import eamarl.uav_mbs
from eamarl.mpe import VecEnv

MPE = ["simple_spread_v3", "simple_tag_v3", "simple_world_comm_v3", "simple_adversary_v3",
       "simple_v3", "simple_push_v3", "simple_reference_v3", "simple_speaker_listener_v4",
       "simple_crypto_v3", "simple_formation_v1", "simple_line_v1", "collect_treasure_v1"]
MODULES = [importlib.import_module(f"eamarl.mpe.{m}") for m in MPE] + [eamarl.uav_mbs]
IDS = MPE + ["uav_mbs"]

# non-default arguments per scenario, for the comparisons with mpe2
VARIANTS = {
    "simple_spread_v3": [{}, {"N": 5, "local_ratio": 0.25, "max_cycles": 40},
                         {"N": 4, "num_agent_neighbors": 2, "num_landmark_neighbors": 3},
                         {"N": 2, "num_agent_neighbors": 3, "num_landmark_neighbors": 1,
                          "terminate_on_success": True}],
    "simple_tag_v3": [{}, {"num_good": 2, "num_adversaries": 4, "num_obstacles": 1},
                      {"num_good": 2, "num_adversaries": 2, "num_obstacles": 3,
                       "num_agent_neighbors": 2, "num_landmark_neighbors": 2},
                      {"num_good": 1, "num_adversaries": 6, "num_agent_neighbors": 9,
                       "terminate_on_success": True}],
    "simple_world_comm_v3": [{}, {"num_good": 3, "num_adversaries": 3, "num_food": 3,
                                  "num_forests": 1, "num_obstacles": 2}],
    "simple_adversary_v3": [{}, {"N": 3, "max_cycles": 30},
                            {"N": 3, "num_agent_neighbors": 1, "num_landmark_neighbors": 4}],
    "simple_v3": [{}, {"max_cycles": 30}],
    "simple_push_v3": [{}, {"max_cycles": 30}],
    "simple_reference_v3": [{}, {"local_ratio": 0.25, "max_cycles": 30}],
    "simple_speaker_listener_v4": [{}, {"max_cycles": 30}],
    "simple_crypto_v3": [{}, {"max_cycles": 30}],
    "simple_formation_v1": [{}, {"N": 3, "max_cycles": 30}, {"N": 9, "terminate_on_success": True}],
    "simple_line_v1": [{}, {"N": 2}, {"N": 7, "max_cycles": 30, "terminate_on_success": True}],
    "collect_treasure_v1": [{}, {"num_collectors": 3, "num_deposits": 3, "num_treasures": 9},
                            {"num_collectors": 2, "num_deposits": 1, "num_treasures": 1,
                             "max_cycles": 40}],
}


@pytest.mark.parametrize("mod", MODULES, ids=IDS)
@pytest.mark.parametrize("continuous", [False, True])
def test_pettingzoo_checks(mod, continuous):
    parallel_api_test(mod.parallel_env(continuous_actions=continuous), num_cycles=60)
    parallel_seed_test(lambda: mod.parallel_env(continuous_actions=continuous), num_cycles=60)
    api_test(mod.env(continuous_actions=continuous), num_cycles=60)
    max_cycles_test(mod)


def _trajectory(env, seed, actions_rng, steps):
    """reset(seed) then steps with actions drawn from `actions_rng` (the same draws for both
    envs): every output of every step."""
    out = [env.reset(seed=seed)[0]]
    for _ in range(steps):
        if not env.agents:
            out.append(("reset", env.reset()[0]))
            continue
        acts = {}
        for a in env.agents:
            sp = env.action_space(a)
            if hasattr(sp, "n"):
                acts[a] = int(actions_rng.integers(sp.n))
            else:
                acts[a] = actions_rng.random(sp.shape[0]).astype(np.float32)
        out.append(env.step(acts)[:4])
    return out


def _same(x, y, path="out"):
    if isinstance(x, dict):
        assert list(x) == list(y), f"{path}: keys {list(x)} vs {list(y)}"
        for k in x:
            _same(x[k], y[k], f"{path}[{k}]")
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y), path
        for i, (a, b) in enumerate(zip(x, y)):
            _same(a, b, f"{path}[{i}]")
    elif isinstance(x, np.ndarray):
        assert x.dtype == y.dtype, f"{path}: dtype {x.dtype} vs {y.dtype}"
        assert np.array_equal(x, y), f"{path}: {x} vs {y}"
    else:
        assert x == y, f"{path}: {x!r} vs {y!r}"


@pytest.mark.parametrize("name", MPE)
@pytest.mark.parametrize("continuous", [False, True])
def test_bit_for_bit_with_mpe2(name, continuous):
    mpe2_mod = importlib.import_module(f"mpe2.{name}")
    ours_mod = importlib.import_module(f"eamarl.mpe.{name}")
    for kwargs in VARIANTS[name]:
        for seed in (0, 7, 123456789):
            kw = dict(kwargs, continuous_actions=continuous)
            ref = _trajectory(mpe2_mod.parallel_env(**kw), seed, np.random.default_rng(seed), 60)
            got = _trajectory(ours_mod.parallel_env(**kw), seed, np.random.default_rng(seed), 60)
            _same(ref, got, f"{name} {kw} seed {seed}")


def _fetch_and_carry(obs, n_types):
    """A scripted collect_treasure policy (discrete actions): an empty-handed collector heads
    for the nearest treasure, a loaded one for the deposit of its type; deposits stay."""
    acts = {}
    for a, o in obs.items():
        if not a.startswith("collector"):
            acts[a] = 0
            continue
        held = o[4:4 + n_types]
        others = o[4 + n_types:]
        target = None
        k = 4 + 2 * n_types
        if held.any():
            h = int(np.argmax(held))
            for j in range(0, len(others), k):
                enc = others[j + 4:j + k]
                if len(enc) == 2 * n_types and enc[h] == 1.0:
                    target = others[j:j + 2]
                    break
        else:
            # the nearest live treasure is the first treasure slot (after the other agents)
            n_agents_other = sum(1 for b in obs if b != a)
            t0 = n_agents_other * k
            target = others[t0:t0 + 2]
        dx, dy = float(target[0]), float(target[1])
        if abs(dx) > abs(dy):
            acts[a] = 2 if dx > 0 else 1
        else:
            acts[a] = 4 if dy > 0 else 3
    return acts


def test_collect_treasure_pickups_and_deliveries_bit_for_bit():
    """Random actions seldom deliver a treasure: a scripted fetch-and-carry policy does, and
    every step (pickups, deliveries, respawns from the copied reset RNG) equals mpe2's."""
    import mpe2.collect_treasure_v1 as ref_mod
    deliveries = 0
    for kw in ({}, {"num_collectors": 3, "num_deposits": 1, "num_treasures": 4}):
        n_types = kw.get("num_deposits", 2)
        for seed in (0, 5):
            ref = ref_mod.parallel_env(max_cycles=200, **kw)
            got = eamarl.mpe.collect_treasure_v1.parallel_env(max_cycles=200, **kw)
            o_ref, _ = ref.reset(seed=seed)
            o_got, _ = got.reset(seed=seed)
            _same(o_ref, o_got)
            world = ref.unwrapped.world
            while ref.agents:
                acts = _fetch_and_carry(o_ref, n_types)
                before = [a.holding for a in world.agents if a.collector]
                out_ref = ref.step(acts)
                out_got = got.step(acts)
                _same(out_ref[:4], out_got[:4])
                o_ref = out_ref[0]
                after = [a.holding for a in world.agents if a.collector]
                deliveries += sum(b is not None and h is None for b, h in zip(before, after))
    assert deliveries >= 5, deliveries


@pytest.mark.parametrize("name", MPE)
def test_benchmark_data_as_mpe2(name):
    """benchmark_data=True: every step's infos equal mpe2's (its shapes and types: tuples,
    ints, arrays, None), both action modes, each argument set."""
    mpe2_mod = importlib.import_module(f"mpe2.{name}")
    ours_mod = importlib.import_module(f"eamarl.mpe.{name}")
    for continuous in (False, True):
        for kwargs in VARIANTS[name]:
            kw = dict(kwargs, continuous_actions=continuous, benchmark_data=True)
            ref, got = mpe2_mod.parallel_env(**kw), ours_mod.parallel_env(**kw)
            _same(ref.reset(seed=3), got.reset(seed=3))
            rng = np.random.default_rng(3)
            while ref.agents:
                acts = {}
                for a in ref.agents:
                    sp = ref.action_space(a)
                    acts[a] = (rng.random(sp.shape[0]).astype(np.float32) if continuous
                               else int(rng.integers(sp.n)))
                out_ref, out_got = ref.step(acts), got.step(acts)
                _same(out_ref, out_got, f"{name} {kw}")
            assert all("benchmark_data" in i for i in out_got[4].values())


def test_uav_mbs_benchmark_data_is_its_coverage_fairness_and_reward():
    env = eamarl.uav_mbs.parallel_env(benchmark_data=True)
    env.reset(seed=2)
    for _ in range(5):
        out = env.step({a: 0 for a in env.agents})  # standing still: never outside, no penalty
        covered, fairness, reward = out[4]["uav_0"]["benchmark_data"]
        assert isinstance(covered, int) and 0 <= covered <= 25 and 0.0 <= fairness <= 1.0
        # every UAV gets the shared reward (the scenario's definition)
        assert reward == out[1]["uav_0"]
        assert all(i["benchmark_data"] == out[4]["uav_0"]["benchmark_data"]
                   for i in out[4].values())


@pytest.mark.parametrize("name,kwargs", [
    ("simple_spread_v3", {"N": 4, "local_ratio": 0.5}),
    ("simple_spread_v3", {"N": 3, "local_ratio": 0.0, "terminate_on_success": True}),
    ("simple_tag_v3", {"num_good": 2, "num_adversaries": 3}),
])
@pytest.mark.parametrize("continuous", [False, True])
def test_curriculum_as_mpe2(name, kwargs, continuous):
    """curriculum=True, with advance_curriculum / set_curriculum_stage called between and
    within episodes: every step and the stage equal mpe2 1.1.1's (whose stage stays 0: spread
    without collision penalty, tag's prey at half speed)."""
    mpe2_mod = importlib.import_module(f"mpe2.{name}")
    ours_mod = importlib.import_module(f"eamarl.mpe.{name}")
    kw = dict(kwargs, curriculum=True, continuous_actions=continuous, max_cycles=30)
    ref, got = mpe2_mod.parallel_env(**kw), ours_mod.parallel_env(**kw)
    rng = np.random.default_rng(11)
    _same(ref.reset(seed=4), got.reset(seed=4))
    changes = {15: None, 40: None, 95: 2, 150: 1}
    for t in range(180):
        if t in changes:
            for e in (ref, got):
                if changes[t] is None:
                    e.unwrapped.advance_curriculum()
                else:
                    e.unwrapped.set_curriculum_stage(changes[t])
            assert ref.unwrapped.curriculum_stage == got.unwrapped.curriculum_stage == 0, t
        if not ref.agents:
            _same(ref.reset(), got.reset(), f"reset at {t}")
            continue
        acts = {}
        for a in ref.agents:
            sp = ref.action_space(a)
            acts[a] = (rng.random(sp.shape[0]).astype(np.float32) if continuous
                       else int(rng.integers(sp.n)))
        _same(ref.step(acts)[:4], got.step(acts)[:4], f"{name} {kw} step {t}")


def test_curriculum_changes_the_rewards_and_the_prey():
    """curriculum=True is not the default world: spread's collision penalty goes, tag's prey
    is slower (the suite above would pass for an option that did nothing, were mpe2's the
    same)."""
    for name, kw in (("simple_spread_v3", {"N": 6, "local_ratio": 1.0}),
                     ("simple_tag_v3", {})):
        mod = importlib.import_module(f"eamarl.mpe.{name}")
        on, off = mod.parallel_env(curriculum=True, **kw), mod.parallel_env(**kw)
        on.reset(seed=10), off.reset(seed=10)
        differ = False
        for _ in range(25):
            acts = {a: 4 for a in on.agents}  # everyone up: spread's agents crowd together
            o1, r1 = on.step(acts)[:2]
            o2, r2 = off.step(acts)[:2]
            differ |= r1 != r2 or any(not np.array_equal(o1[a], o2[a]) for a in o1)
        assert differ, name


def test_vecenv_refuses_benchmark_data():
    with pytest.raises(ValueError, match="parallel_env\\(benchmark_data=True\\)"):
        VecEnv("simple_spread_v3", 2, benchmark_data=True)


def test_float64_and_out_of_range_actions_as_mpe2():
    """mpe2 subtracts each agent's action in its own dtype and clips out-of-range values."""
    import mpe2.simple_spread_v3 as ref_mod
    ref = ref_mod.parallel_env(continuous_actions=True)
    got = eamarl.mpe.simple_spread_v3.parallel_env(continuous_actions=True)
    rng = np.random.default_rng(3)
    _same(ref.reset(seed=3), got.reset(seed=3))
    import warnings
    for t in range(25):
        acts = {}
        for i, a in enumerate(ref.agents):
            x = rng.random(5) * 1.4 - 0.2  # some outside [0, 1]
            acts[a] = x if (t + i) % 2 else x.astype(np.float32)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _same(ref.step(acts)[:4], got.step(acts)[:4], f"step {t}")


def test_render_rgb_array():
    env = eamarl.mpe.simple_tag_v3.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3  # bodies drawn, not a blank image


def test_bad_arguments_are_clear_errors():
    with pytest.raises(TypeError, match="nope"):
        eamarl.mpe.simple_spread_v3.parallel_env(nope=1)
    with pytest.raises(ValueError, match="N"):
        eamarl.mpe.simple_spread_v3.parallel_env(N=-1)
    env = eamarl.mpe.simple_spread_v3.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing agents"):
        env.step({"agent_0": 0})
    with pytest.raises(ValueError, match="not in Discrete"):
        env.step({a: 9 for a in env.agents})
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)


def test_the_readme_vecenv_example_as_written():
    """docs/python.md: `VecEnv("simple_spread_v3", num_envs=1024, seed=0, N=3)` then `vec.reset()`:
    world k is mpe2's reset(seed=0 + k); later resets continue each world's stream."""
    import mpe2.simple_spread_v3 as ref_mod
    vec = VecEnv("simple_spread_v3", num_envs=1024, seed=0, N=3)   # world k seeded 0 + k
    obs = vec.reset()                                     # [1024, 3, 18] float32
    assert obs.shape == (1024, 3, 18) and obs.dtype == np.float32
    ref = ref_mod.parallel_env(N=3)
    for k in (0, 1, 1023):
        first = ref.reset(seed=k)[0]
        assert np.array_equal(obs[k], np.stack([first[a] for a in ref.agents])), k
    again = vec.reset()  # continues: world 0's second episode
    ref.reset(seed=0)
    nxt = ref.reset()[0]
    assert np.array_equal(again[0], np.stack([nxt[a] for a in ref.agents]))
    assert not np.array_equal(again[0], obs[0])


@pytest.mark.parametrize("name", MPE)
@pytest.mark.parametrize("continuous", [False, True])
def test_vecenv_equals_parallel_envs(name, continuous):
    """World k of a VecEnv seeded s is parallel_env reset with s + k, through autoresets."""
    n, seed, steps = 3, 11, 60
    vec = VecEnv(name, n, seed=seed, continuous_actions=continuous)
    envs = [importlib.import_module(f"eamarl.mpe.{name}").parallel_env(
        continuous_actions=continuous) for _ in range(n)]
    obs = vec.reset(seed=seed)
    ref = [e.reset(seed=seed + k)[0] for k, e in enumerate(envs)]
    rng = np.random.default_rng(0)
    for t in range(steps):
        for k in range(n):
            for i, a in enumerate(vec.agents):
                d = vec.obs_dims[i]
                assert np.array_equal(obs[k, i, :d], ref[k][a]), (t, k, a)
        if continuous:
            acts = rng.random((n, vec.n_agents, max(vec.act_dims))).astype(np.float32)
        else:
            acts = np.stack([rng.integers(0, vec.discrete_sizes) for _ in range(n)])
        obs, rew, term, trunc = vec.step(acts)
        for k, e in enumerate(envs):
            da = {a: (acts[k, i, :vec.act_dims[i]] if continuous else int(acts[k, i]))
                  for i, a in enumerate(vec.agents)}
            o, r, _, tr, _ = e.step(da)
            assert [r[a] for a in vec.agents] == list(rew[k])
            assert bool(trunc[k, 0]) == tr[vec.agents[0]]
            if tr[vec.agents[0]]:
                final = vec.final_observations
                for i, a in enumerate(vec.agents):
                    assert np.array_equal(final[k, i, :vec.obs_dims[i]], o[a])
                o = e.reset()[0]
            ref[k] = o


def test_numpy_exp_is_reproduced():
    """The exp eamarl picked for the boundary penalty is the installed numpy's, bit for bit."""
    from eamarl._eamarl import exp_variants
    from eamarl._env import NUMPY_EXP
    rng = np.random.default_rng(0)
    pick = 1 if NUMPY_EXP == "svml" else 0
    for x in rng.uniform(-30, 30, 20000):
        assert exp_variants(float(x))[pick] == float(np.exp(np.float64(x))), (NUMPY_EXP, x)
