"""docs/speed.md's Speed table from the JSON that scripts/speed-table.sh wrote into DIR.

Usage: python3 scripts/speed_table.py DIR
"""
import json, sys
out = sys.argv[1]
def load(name):
    return json.load(open(f"{out}/{name}.json"))
def med(d, k):
    return d[k]["median"]
def f(x, digits=0):
    return "—" if x is None else f"{x:,.{digits}f}"
import math, os


def growth(ns, values):
    """The least-squares slope of log(value) on log(N): the value grows as N^slope."""
    xs = [math.log(n) for n in ns]
    ys = [math.log(v) for v in values]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def side_by_side(ns, first, second, extra=lambda n: None):
    """One row per N of two benches (the JSON files first(n) and second(n)): both update rounds,
    their ratio, s / 1000 episodes and EA(E=3)'s, first -> second, then `extra(n)`'s cell when it
    gives one. Returns each N's (first, second) rounds."""
    rounds = {}
    for n in ns:
        a, b = load(first(n)), load(second(n))
        ra, rb = med(a, "update_round_ms"), med(b, "update_round_ms")
        rounds[n] = (ra, rb)
        cells = [str(n), f"{ra:,.1f} ms", f"{rb:,.1f} ms", f"{rb / ra:.2f}",
                 f"{f(med(a, 's_per_1000_episodes'), 1)} → {f(med(b, 's_per_1000_episodes'), 1)}",
                 f"{f(med(a, 'ea3_s_per_1000_episodes'), 1)} → {f(med(b, 'ea3_s_per_1000_episodes'), 1)}"]
        cells += [c for c in [extra(n)] if c is not None]
        print("| " + " | ".join(cells) + " |")
    return rounds
# the main table, when this folder has it (SHARING_ONLY=1 scripts/speed-table.sh writes only
# the sharing table's files)
if os.path.exists(f"{out}/eamarl-flex-t1.json"):
    rows = []
    for threads in (1, 2):
        for device in ("flex", "ndarray"):
            d = load(f"eamarl-{device}-t{threads}")
            rows.append((f"eamarl, {device}", threads, med(d, "env_steps_per_s"),
                         med(d, "acting_steps_per_s"), med(d, "update_round_ms"),
                         med(d, "s_per_1000_episodes"), med(d, "ea3_s_per_1000_episodes")))
    for threads in (1, 2):
        p = load(f"peers-t{threads}")
        b = p["benchmarl_maddpg"]
        rows.append((f"BenchMARL MADDPG (torch {b['torch'].split('+')[0]}) on mpe2", threads, None,
                     b["acting_steps_per_s"], b["update_round_ms"], b["s_per_1000_episodes"], None))
        v = p["benchmarl_maddpg_vmas"]
        rows.append((f"BenchMARL MADDPG (torch {v['torch'].split('+')[0]}) on VMAS, {v['envs']} envs",
                     threads, None, v["acting_steps_per_s"], v["update_round_ms"],
                     v["s_per_1000_episodes"], None))
        rows.append(("mpe2 1.1.1 env alone", threads, p["mpe2_env_steps_per_s"], None, None, None, None))
    rows.sort(key=lambda r: (r[0].startswith("BenchMARL") + 2 * r[0].startswith("mpe2"), r[0], r[1]))
    print("| implementation | threads | env joint steps/s | acting steps/s | ms per update round | s / 1000 episodes, MADDPG | s / 1000 episodes, EA(E=3) | MADDPG faster than the fastest peer |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    # each eamarl row against the fastest peer run with the same threads (s / 1000 episodes)
    peer = {t: min(r[5] for r in rows if r[0].startswith("BenchMARL") and r[1] == t) for t in (1, 2)}
    for name, t, env, act, upd, ep, ea in rows:
        if name.startswith("mpe2") and t == 2:
            continue  # mpe2 is pure Python: one thread whatever torch is given
        ratio = f"{peer[t] / ep:.1f}×" if name.startswith("eamarl") else "—"
        print(f"| {name} | {t} | {f(env)} | {f(act)} | {f(upd, 1)} | {f(ep, 1)} | {f(ea, 1)} | {ratio} |")

# parameter sharing as the agents grow, when scripts/speed-table.sh measured it
ns = [n for n in (3, 6, 12, 24) if all(os.path.exists(f"{out}/sharing-n{n}-{s}.json") for s in ("false", "all"))]
if ns:
    print()
    print("| agents N | update round, unshared | update round, shared (\"all\") | shared ÷ unshared | s / 1000 episodes MADDPG, unshared → shared | EA(E=3), unshared → shared |")
    print("| --- | --- | --- | --- | --- | --- |")
    rounds = side_by_side(ns, lambda n: f"sharing-n{n}-false", lambda n: f"sharing-n{n}-all")
    if len(ns) >= 2:
        slope = lambda k: growth(ns, [rounds[n][k] for n in ns])
        print()
        print(f"Update round grows as N^{slope(0):.2f} unshared and N^{slope(1):.2f} shared (least squares on N = {', '.join(map(str, ns))}).")

# the many-agent table (MANY_ONLY=1 scripts/speed-table.sh): PIC's spread, team critics
many = [n for n in (3, 6, 15, 30) if all(os.path.exists(f"{out}/many-n{n}-{c}.json") for c in ("mlp", "pic"))]
if many:
    peers = {}
    if os.path.exists(f"{out}/peers-many.json"):
        with open(f"{out}/peers-many.json") as fh:
            for r in json.load(fh)["benchmarl_maddpg_vmas_shared"]:
                peers[r["n_agents"]] = r
    print()
    print("| agents N | update round, MLP team critic | PIC team critic | PIC ÷ MLP | s / 1000 episodes, MLP → PIC | EA(E=3), MLP → PIC | BenchMARL shared on VMAS: round, s / 1000 episodes |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    def peer(n):
        b = peers.get(n)
        return f"{b['update_round_ms']:,.0f} ms, {b['s_per_1000_episodes']:,.1f} s" if b else "—"
    rounds = side_by_side(many, lambda n: f"many-n{n}-mlp", lambda n: f"many-n{n}-pic", peer)
    if len(many) >= 2:
        g = lambda k: growth(many, [rounds[n][k] for n in many])
        print()
        print(f"Update round grows as N^{g(0):.2f} with the MLP team critic and N^{g(1):.2f} with PIC's (least squares on N = {', '.join(map(str, many))}).")
