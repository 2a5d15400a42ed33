"""eamarl's UAV mobile base stations (the EA paper's scenario, `[env.uav_mbs]` of a config) as a
PettingZoo environment: N UAVs cover PoIs drawn from a Gaussian mixture. Its physics is the
original MPE's (integrator and action sign), as the paper's; continuous actions are
Box(0, 1, (5,)) with u = (a1 - a2, a3 - a4)."""

from eamarl._env import make_module


def _benchmark(agent, v, narrow):
    """(PoIs covered now, fairness, the shared reward) of the step."""
    return (int(v[0]), float(v[1]), float(v[2]))


parallel_env, env = make_module(
    "uav_mbs",
    {"max_cycles": 25, "n_uavs": 3, "n_pois": 25,
     "centres": [[-0.5, 0.5], [0.5, 0.4], [0.0, -0.5]], "sigma": 0.15, "r_cov": 0.3},
    _benchmark,
)
raw_env = env
