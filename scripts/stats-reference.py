#!/usr/bin/env python3
"""Reference values for the report's statistics, computed with SciPy.

Writes tests/data/stats-reference.json, which tests/report_stats.rs checks the Rust
implementation against. Regenerate with:

    pip install scipy numpy
    python3 scripts/stats-reference.py > tests/data/stats-reference.json
"""
import json
import sys

import numpy as np
import scipy
from scipy import stats

rng = np.random.default_rng(20261222)


def sample(n, loc=0.0, decimals=None):
    v = rng.normal(loc, 1.0, n)
    if decimals is not None:
        v = np.round(v, decimals)
    return [float(x) for x in v]


cases = {"scipy": scipy.__version__, "kruskal": [], "friedman": [], "mannwhitneyu": [],
         "wilcoxon": [], "t975": []}

for groups in [
    [sample(10), sample(10, 0.5), sample(10, 1.0)],
    [sample(5), sample(7, 0.2), sample(6, 2.0), sample(5)],
    [sample(10, decimals=1), sample(10, 0.3, decimals=1), sample(10, 0.1, decimals=1)],
    [sample(10, 0.1 * i) for i in range(11)],
]:
    r = stats.kruskal(*groups)
    cases["kruskal"].append({"groups": groups, "statistic": float(r.statistic),
                             "p_value": float(r.pvalue)})

for k, n, decimals in [(3, 10, None), (11, 10, None), (4, 6, 0), (5, 12, 1)]:
    treatments = [sample(n, 0.15 * t, decimals) for t in range(k)]
    r = stats.friedmanchisquare(*treatments)
    blocks = [[treatments[t][b] for t in range(k)] for b in range(n)]
    cases["friedman"].append({"blocks": blocks, "statistic": float(r.statistic),
                              "p_value": float(r.pvalue)})

for n1, n2, shift, decimals in [(5, 6, 1.0, None), (8, 12, 0.5, None), (10, 10, 0.8, None),
                                (10, 10, 0.3, 0), (25, 25, 0.4, None), (3, 4, 0.0, None)]:
    x, y = sample(n1, shift, decimals), sample(n2, 0.0, decimals)
    r = stats.mannwhitneyu(x, y, alternative="two-sided")
    cases["mannwhitneyu"].append({"x": x, "y": y, "statistic": float(r.statistic),
                                  "p_value": float(r.pvalue)})

for n, shift, decimals in [(10, 0.6, None), (25, 0.3, None), (8, 0.5, 1), (12, 0.2, 0),
                           (30, 0.4, 1), (6, 0.0, None), (60, 0.2, None)]:
    x, y = sample(n, shift, decimals), sample(n, 0.0, decimals)
    r = stats.wilcoxon(x, y)
    cases["wilcoxon"].append({"x": x, "y": y, "statistic": float(r.statistic),
                              "p_value": float(r.pvalue)})

# 14 pairs, one of them equal (a zero): more than 13 pairs, so the normal approximation.
x = sample(14, 0.3)
y = sample(14)
y[5] = x[5]
r = stats.wilcoxon(x, y)
cases["wilcoxon"].append({"x": x, "y": y, "statistic": float(r.statistic),
                          "p_value": float(r.pvalue)})
# 13 pairs with a zero: the exact permutation test.
x = sample(13, 0.5)
y = sample(13)
y[2] = x[2]
r = stats.wilcoxon(x, y)
cases["wilcoxon"].append({"x": x, "y": y, "statistic": float(r.statistic),
                          "p_value": float(r.pvalue)})

for df in [1, 2, 4, 9, 24, 120]:
    cases["t975"].append({"df": df, "value": float(stats.t.ppf(0.975, df))})

json.dump(cases, sys.stdout, indent=1)
sys.stdout.write("\n")
