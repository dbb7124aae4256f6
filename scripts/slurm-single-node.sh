#!/usr/bin/env bash
# A real single-node SLURM cluster on this machine, for the cluster test: Debian's slurm-wlm
# with munge, one node (this host, all its CPUs), one partition. Needs root.
#
#   scripts/slurm-single-node.sh install   # apt packages (slurm-wlm, munge)
#   scripts/slurm-single-node.sh start     # configure, start munged, slurmctld, slurmd; wait idle
#   scripts/slurm-single-node.sh stop
#
# Its configuration is private, /var/lib/dyret-slurm/slurm.conf (the system's /etc/slurm is left
# alone): SLURM's commands find it through SLURM_CONF, which the caller exports (`.ci/run` does).
# Processes are tracked without cgroups (proctrack/linuxproc, task/none), so it runs in a
# container too. Loopback only: the controller and the node are this host on 127.0.0.1.
set -euo pipefail

state=/var/lib/dyret-slurm
conf=$state/slurm.conf
log=/var/log/dyret-slurm
export SLURM_CONF=$conf

if [ "$(id -u)" != 0 ]; then
  echo "$0: needs root (it installs packages and runs slurmctld and slurmd)" >&2
  exit 1
fi

install() {
  local missing=()
  for p in slurm-wlm munge; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${missing[@]}" >/dev/null
  fi
}

start() {
  local host cpus mem
  host=$(hostname -s)
  cpus=$(nproc)
  mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 / 2 ))
  mkdir -p "$state/ctld" "$state/d" "$log" /run/munge /var/lib/munge /var/log/munge /etc/munge
  if [ ! -s /etc/munge/munge.key ]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
  fi
  chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
  chmod 0400 /etc/munge/munge.key
  chmod 0755 /run/munge
  pgrep -x munged >/dev/null || su -s /bin/sh munge -c /usr/sbin/munged \
    || /usr/sbin/munged --force
  cat > "$conf" <<CONF
ClusterName=dyret-ci
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/d
SlurmctldPidFile=/run/dyret-slurmctld.pid
SlurmdPidFile=/run/dyret-slurmd.pid
SlurmctldLogFile=$log/slurmctld.log
SlurmdLogFile=$log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
KillWait=10
MpiDefault=none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
  running /run/dyret-slurmctld.pid || /usr/sbin/slurmctld -f "$conf"
  running /run/dyret-slurmd.pid || /usr/sbin/slurmd -f "$conf"
  for _ in $(seq 1 60); do
    if sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
      sinfo
      return 0
    fi
    scontrol update nodename="$host" state=resume >/dev/null 2>&1 || true
    sleep 1
  done
  echo "the SLURM node did not come up:" >&2
  sinfo >&2 || true
  tail -20 "$log/slurmctld.log" "$log/slurmd.log" >&2 || true
  return 1
}

# Whether the daemon of this pid file runs.
running() {
  [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null
}

stop() {
  for pid in /run/dyret-slurmd.pid /run/dyret-slurmctld.pid; do
    if running "$pid"; then kill "$(cat "$pid")" || true; fi
  done
}

case "${1:-}" in
  install) install ;;
  start) start ;;
  stop) stop ;;
  *) echo "usage: $0 install|start|stop" >&2; exit 2 ;;
esac
