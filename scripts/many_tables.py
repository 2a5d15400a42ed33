#!/usr/bin/env python3
"""Rewrite the many-agent section's two tables in runs/reference/README.md (each cell's seeds,
greedy reward, 95% CI, episodes to MADDPG's final reward and those episodes priced at
docs/speed.md's one-thread speeds; the gains with N) and its run counts (also in README.md and
docs/results.md) from runs/reference/many/nN-eval.csv, after `scripts/many-grid.sh report`.
The prose around them is written by hand. tests/it/docs.rs checks the first table's rewards.

    python3 scripts/many_tables.py
"""
import csv
import glob
import json
import os
import re

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
MANY = os.path.join(ROOT, "runs/reference/many")
# s / 1000 training episodes, flex, one thread (docs/speed.md's "Many agents" table)
BENCH = {3: dict(maddpg=6.3, ea3=20.6, pic=20.0, pic_ea3=78.6),
         6: dict(maddpg=13.8, ea3=52.1, pic=47.9, pic_ea3=158.5),
         15: dict(maddpg=32.7, ea3=121.8, pic=99.4, pic_ea3=405.2),
         30: dict(maddpg=65.2, ea3=246.0, pic=215.8, pic_ea3=808.6)}
LABEL = dict(maddpg="MADDPG (MLP team critic)", ea3="EA-MADDPG(E=3)", pic="PIC-MADDPG",
             pic_ea3="PIC + EA3")
# the control (configs/experiments/many_control.toml: PIC with 4 updates per interval, no
# shuffle): its rows follow the grid's at the N where its runs have landed
CONTROL = {"pic-updates_per_interval4": "PIC, 4 updates per interval (control)"}


def num(x):
    return f"{x:.3f}".replace("-", "\u2212")


def rewards(n):
    with open(os.path.join(MANY, f"n{n}-eval.csv")) as f:
        rows = [r for r in csv.DictReader(f) if r["metric"] == "reward"]
    return {r["group"].split("-", 1)[1]: r for r in rows}


def cells_table(reports):
    out = []
    for n, by in reports.items():
        best = max((k for k in by if k in LABEL), key=lambda k: float(by[k]["mean"]))
        for k, label in dict(LABEL, **CONTROL).items():
            if k not in by:
                if k in LABEL:
                    out.append(f"| {n} | {label} | 0 | (training) | | |")
                continue
            r, seeds = by[k], int(by[k]["seeds"])
            ci = f" [{num(float(r['ci95_low']))}, {num(float(r['ci95_high']))}]" if seeds > 1 else ""
            val = num(float(r["mean"]))
            val = f"**{val}**" if k == best else val
            e = r["episodes_to_target"]
            if e in ("", "None"):
                t = "not reached | —"
            elif k in BENCH[n]:
                t = f"{int(e):,} | {int(e) * BENCH[n][k] / 1000:.0f} s"
            else:
                t = f"{int(e):,} | not benched"
            out.append(f"| {n} | {label} | {seeds} | {val}{ci} | {t} |")
    return "\n".join(out) + "\n"


def gains_table(reports):
    def gain(a, b):
        d = a - b
        return f"{d:+.3f} ({100 * d / abs(b):.1f}%)".replace("-", "\u2212")
    out = []
    for n, by in reports.items():
        m = {k: float(r["mean"]) for k, r in by.items()}
        if not all(k in m for k in LABEL):
            continue
        pairs = [("ea3", "maddpg"), ("pic", "maddpg"), ("pic_ea3", "pic"), ("pic_ea3", "ea3")]
        out.append(f"| {n} | " + " | ".join(gain(m[a], m[b]) for a, b in pairs) + " |")
    return "\n".join(out) + "\n"


def replace_after(text, header, body):
    a = text.index(header) + len(header)
    b = text.index("\n\n", a) + 1
    return text[:a] + body + text[b:]


reports = {n: rewards(n) for n in BENCH}
path = os.path.join(ROOT, "runs/reference/README.md")
text = open(path).read()
text = replace_after(text, "| N | row | seeds | greedy reward [95% CI] | episodes to MADDPG's final "
                     "reward | training seconds to it at the bench's speed |\n| --- | --- | --- "
                     "| --- | --- | --- |\n", cells_table(reports))
text = replace_after(text, "| N | EA3 over MADDPG (MLP critic) | PIC over MADDPG | PIC + EA3 over "
                     "PIC | PIC + EA3 over EA3 |\n| --- | --- | --- | --- | --- |\n", gains_table(reports))
done = sum(json.load(open(s))["status"] == "finished"
           for s in glob.glob(os.path.join(MANY, "many*/summary.json"))
           if not any(k in s for k in CONTROL))
text = re.sub(r"\d+ of its 48 runs", f"{done} of its 48 runs", text)
open(path, "w").write(text)
for p in ("README.md", "docs/results.md"):
    p = os.path.join(ROOT, p)
    t = re.sub(r"\d+ of 48 runs", f"{done} of 48 runs", open(p).read())
    open(p, "w").write(t)
print(f"{done} of 48 runs; tables rewritten in {os.path.relpath(path, ROOT)}")
