#!/bin/bash
# The README's main job through the daemon on the simulated robot, every prompt answered with
# Enter, optionally with the daemon killed (SIGKILL) at random moments and restarted on the same
# state directory: it must end at the in-process hypervolume.
#
#   scripts/daemon-main-job.sh [KILLS]      (after `cargo build --release`)
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=target/release/dyret
KILLS=${1:-0}
W=$(mktemp -d /tmp/dyret-daemon-main-job.XXXX)
S=$W/sock
D=$W/state
start_daemon() {
  "$BIN" daemon --sim --sim-speed max --socket "$S" --state-dir "$D" >>"$W/daemon.log" 2>&1 &
  DPID=$!
  for _ in $(seq 1 600); do
    if [ -S "$S" ] && "$BIN" status --socket "$S" >/dev/null 2>&1; then return 0; fi
    sleep 0.1
  done
  echo "the daemon did not come up: $W/daemon.log" >&2
  exit 1
}
kills=0
while true; do
  start_daemon
  yes '' | "$BIN" evolve --socket "$S" --complexity 0.2 --evaluations 64 --seed 1 >>"$W/evolve.out" 2>&1 &
  EPID=$!
  if [ "$kills" -lt "$KILLS" ]; then
    # Within the first seconds: the whole run takes a few seconds at --sim-speed max.
    sleep "$(awk -v r="$RANDOM" 'BEGIN { printf "%.2f", 0.2 + 1.5 * r / 32767 }')"
    if kill -0 "$EPID" 2>/dev/null; then
      kill -9 "$DPID"
      kills=$((kills + 1))
      done_now=$(cat "$D"/*/journal.jsonl 2>/dev/null | grep -c '"event":"evaluation_result"' || true)
      echo "kill -9 #$kills after $done_now evaluations"
      wait "$EPID" 2>/dev/null || true
      wait "$DPID" 2>/dev/null || true
      rm -f "$S"
      continue
    fi
  fi
  wait "$EPID" || true
  break
done
grep -E "final hypervolume|evaluations in" "$W/evolve.out" | tail -2
kill "$DPID" 2>/dev/null || true
wait "$DPID" 2>/dev/null || true
echo "interrupted attempts journaled: $(cat "$D"/*/journal.jsonl | grep -c '"event":"fault"' || true) (files in $W)"
