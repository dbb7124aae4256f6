#!/usr/bin/env python3
"""The tables of docs/grid.md "Results" (stdlib only).

Usage: python3 docs/grid/grid_stats.py GRID_DIR/report/experiments.csv

From `dyret report`'s experiments.csv: mean ± sd of the final hypervolume per budget and
complexity, the best cell per budget, exact two-sided Mann-Whitney U tests of every other cell
against it, and Spearman's rho between complexity and final hypervolume. From the journals in
GRID_DIR (the parent of report/): per complexity, how many kept evaluations fell or walked the
full metre, and the mean over runs of each run's fastest gait.
"""
import csv
import glob
import itertools
import json
import os
import math
import statistics
import sys
from collections import defaultdict

path = sys.argv[1]
rows = list(csv.DictReader(open(path)))
cells = defaultdict(list)
for r in rows:
    if r["finished"] == "true":
        cells[(int(r["budget"]), float(r["complexity"]))].append(float(r["final_hypervolume"]))

budgets = sorted({b for b, _ in cells})
cs = sorted({c for _, c in cells})


def mwu_p(a, b):
    """Exact two-sided Mann-Whitney U p-value, by enumerating every split of the pooled values."""
    n, m = len(a), len(b)
    allv = a + b
    def ustat(sa, sb):
        return sum((1.0 if x > y else 0.5 if x == y else 0.0) for x in sa for y in sb)
    u_obs = ustat(a, b)
    mean_u = n * m / 2
    extreme = 0
    total = 0
    for idx in itertools.combinations(range(n + m), n):
        sa = [allv[i] for i in idx]
        sb = [allv[i] for i in range(n + m) if i not in idx]
        u = ustat(sa, sb)
        total += 1
        if abs(u - mean_u) >= abs(u_obs - mean_u) - 1e-12:
            extreme += 1
    return extreme / total


def spearman(xs, ys):
    def ranks(v):
        order = sorted(range(len(v)), key=lambda i: v[i])
        r = [0.0] * len(v)
        i = 0
        while i < len(v):
            j = i
            while j + 1 < len(v) and v[order[j + 1]] == v[order[i]]:
                j += 1
            for k in range(i, j + 1):
                r[order[k]] = (i + j) / 2 + 1
            i = j + 1
        return r
    rx, ry = ranks(xs), ranks(ys)
    mx, my = statistics.mean(rx), statistics.mean(ry)
    num = sum((a - mx) * (b - my) for a, b in zip(rx, ry))
    den = math.sqrt(sum((a - mx) ** 2 for a in rx) * sum((b - my) ** 2 for b in ry))
    return num / den


print("| complexity | " + " | ".join(f"{c:g}" for c in cs) + " |")
print("|---|" + "---|" * len(cs))
for b in budgets:
    means = {c: statistics.mean(cells[(b, c)]) for c in cs if cells.get((b, c))}
    best = max(means, key=means.get)
    out = []
    for c in cs:
        v = cells.get((b, c), [])
        if not v:
            out.append("–")
            continue
        sd = statistics.stdev(v) if len(v) > 1 else 0.0
        s = f"{statistics.mean(v):.2f} ± {sd:.2f}"
        out.append(f"**{s}**" if c == best else s)
    print(f"| budget {b} (n = {min(len(cells[(b, c)]) for c in cs)}) | " + " | ".join(out) + " |")
print()
print("| budget | best mean | cells not different from it (exact Mann–Whitney, p ≥ 0.05) | Spearman ρ(complexity, hypervolume), all runs |")
print("|---|---|---|---|")
for b in budgets:
    means = {c: statistics.mean(cells[(b, c)]) for c in cs if cells.get((b, c))}
    best = max(means, key=means.get)
    same = []
    for c in cs:
        if c == best or not cells.get((b, c)):
            continue
        p = mwu_p(cells[(b, best)], cells[(b, c)])
        if p >= 0.05:
            same.append(f"{c:g} (p={p:.2f})")
    xs, ys = [], []
    for c in cs:
        for v in cells.get((b, c), []):
            xs.append(c)
            ys.append(v)
    rho = spearman(xs, ys)
    print(f"| {b} | {best:g} ({means[best]:.2f}) | {', '.join(same) or 'none'} | {rho:+.2f} (n = {len(xs)}) |")

# Falls and 1 m finishes per complexity (all budgets, every kept evaluation), from the journals.
root = os.path.dirname(os.path.dirname(os.path.abspath(path)))  # DIR/report/experiments.csv -> DIR
stats = defaultdict(lambda: [0, 0, 0, 0.0])  # n, fell, reached, best speed sum
for d in sorted(glob.glob(os.path.join(root, "c*-e*-r*"))):
    cfg = json.load(open(os.path.join(d, "config.json")))
    c = float(cfg["complexity"])
    best = 0.0
    for line in open(os.path.join(d, "journal.jsonl")):
        if '"evaluation_result"' not in line:
            continue
        e = json.loads(line)
        raw = e["raw"]
        s = stats[c]
        s[0] += 1
        s[1] += bool(raw["fell"])
        s[2] += (not raw["fell"]) and raw["distance_m"] >= 1.0
        best = max(best, e["fitness"]["speed_m_per_min"])
    stats[c][3] += best
runs = defaultdict(int)
for d in glob.glob(os.path.join(root, "c*-e*-r*")):
    runs[float(json.load(open(os.path.join(d, "config.json")))["complexity"])] += 1
print()
print("| complexity | " + " | ".join(f"{c:g}" for c in sorted(stats)) + " |")
print("|---|" + "---|" * len(stats))
print("| evaluations | " + " | ".join(str(stats[c][0]) for c in sorted(stats)) + " |")
print("| fell | " + " | ".join(f"{100*stats[c][1]/stats[c][0]:.0f} %" for c in sorted(stats)) + " |")
print("| walked the 1 m | " + " | ".join(f"{100*stats[c][2]/stats[c][0]:.0f} %" for c in sorted(stats)) + " |")
print("| fastest gait of a run, mean, m/min | " + " | ".join(f"{stats[c][3]/runs[c]:.1f}" for c in sorted(stats)) + " |")
