#!/usr/bin/env bash
# dyret's NSGA-II against pymoo's on ZDT1 with the same operators, 25 seeds each: the final
# population's front hypervolume at (1.1, 1.1), medians, and a one-sided Mann–Whitney test of
# "pymoo's is higher". Needs `pip install pymoo scipy`. Usage: scripts/zdt1-compare.sh [SEEDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=${1:-25}
out=${OUT:-target/zdt1-compare}
mkdir -p "$out"
cargo build --release -q --example zdt
: > "$out/dyret.jsonl"
for s in $(seq 1 "$seeds"); do
  target/release/examples/zdt --problem zdt1 --n-var 30 --pop 100 --evaluations 25000 \
    --seed "$s" --sigma 0.1666667 --gene-prob 0.0333333 --bounds clamp >> "$out/dyret.jsonl"
done
python3 scripts/zdt1-pymoo.py --seeds "1-$seeds" > "$out/pymoo.jsonl"
python3 - "$out" <<'PY'
import json, statistics, sys
from scipy.stats import mannwhitneyu
out = sys.argv[1]
d = [json.loads(l) for l in open(f"{out}/dyret.jsonl")]
p = [json.loads(l) for l in open(f"{out}/pymoo.jsonl")]
dh, ph = [x["hypervolume"] for x in d], [x["hypervolume"] for x in p]
print(f"dyret: median {statistics.median(dh):.4f}, min {min(dh):.4f}, max {max(dh):.4f}, "
      f"repeated evaluations {sum(x['repeated_evaluations'] for x in d)}, "
      f"children redrawn {sum(x['redrawn_children'] for x in d)} ({len(dh)} seeds)")
print(f"pymoo: median {statistics.median(ph):.4f}, min {min(ph):.4f}, max {max(ph):.4f} ({len(ph)} seeds)")
r = mannwhitneyu(ph, dh, alternative="greater")
print(f"one-sided Mann-Whitney U, pymoo > dyret: U = {r.statistic}, p = {r.pvalue:.4f}")
PY
