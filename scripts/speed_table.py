"""The README's Speed table from the JSON that scripts/speed-table.sh wrote into DIR.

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
    rows.append(("mpe2 1.1.1 env alone", threads, p["mpe2_env_steps_per_s"], None, None, None, None))
rows.sort(key=lambda r: (r[0].startswith("BenchMARL") + 2 * r[0].startswith("mpe2"), r[0], r[1]))
print("| implementation | threads | env joint steps/s | acting steps/s | ms per update round | s / 1000 episodes, MADDPG | s / 1000 episodes, EA(E=3) |")
print("| --- | --- | --- | --- | --- | --- | --- |")
for name, t, env, act, upd, ep, ea in rows:
    if name.startswith("mpe2") and t == 2:
        continue  # mpe2 is pure Python: one thread whatever torch is given
    print(f"| {name} | {t} | {f(env)} | {f(act)} | {f(upd, 1)} | {f(ep, 1)} | {f(ea, 1)} |")
