#!/usr/bin/env bash
# Side-by-side speed of two dyret builds on the simulated robot: PAIRS interleaved runs of
# `dyret sim bench --worlds 1 --json` (one world, one thread, the thread's CPU time), printed
# per run and as min / median / max of each build and of the per-pair ratio. On a shared machine
# only side-by-side pairs mean anything.
#
#   scripts/sim-speed-pairs.sh BASE_BIN NEW_BIN [PAIRS] [DT_MS]
#
# A build with stock rapier3d for BASE_BIN: a checkout with the `[patch.crates-io]` section of
# Cargo.toml removed, `cargo build --release --target-dir /tmp/stock-target`.
set -euo pipefail
base=${1:?base binary}
new=${2:?new binary}
pairs=${3:-5}
dt=${4:-2.5}
python3 - "$pairs" <<PY
import subprocess, statistics, sys
pairs = int(sys.argv[1])
def rtf(binary):
    out = subprocess.run([binary, "sim", "bench", "--worlds", "1", "--dt-ms", "$dt", "--json"],
                         check=True, capture_output=True, text=True).stdout
    import json
    d = json.loads(out)
    return d["real_time_factor"], d["distance_m"]
b, n, r = [], [], []
for i in range(pairs):
    (rb, db), (rn, dn) = rtf("$base"), rtf("$new")
    b.append(rb); n.append(rn); r.append(rn / rb)
    print(f"pair {i + 1}: base {rb:6.1f}x ({db:.6f} m)   new {rn:6.1f}x ({dn:.6f} m)   ratio {rn / rb:.2f}")
fmt = lambda v: f"{min(v):.2f} / {statistics.median(v):.2f} / {max(v):.2f}"
print(f"step $dt ms, {pairs} pairs, min / median / max")
print(f"  base  real-time factor {fmt(b)}")
print(f"  new   real-time factor {fmt(n)}")
print(f"  ratio new / base       {fmt(r)}")
PY
