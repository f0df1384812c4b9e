#!/usr/bin/env bash
# A one-node Slurm on this machine, for testing deploy/slurm/ (docs/cluster.md):
#
#   scripts/slurm-local.sh [start]   install slurm-wlm and munge if missing, write the config,
#                                    start munged, slurmctld and slurmd, wait for the node idle
#   scripts/slurm-local.sh status    sinfo and squeue
#   scripts/slurm-local.sh stop      cancel this cluster's jobs (a pegrl training checkpoints on
#                                    the SIGTERM), then stop the three daemons
#
# Needs root (apt-get, /etc/slurm, the daemons). No systemd: the daemons are started directly and
# stopped by their pid files. Everything stays on this host (the node's address is 127.0.0.1).
# The node is this host with its real CPU count and memory (`slurmd -C`); select/cons_tres with
# CR_CPU_Memory, proctrack/linuxproc and task/none (no cgroups, which containers often lack), no
# accounting database; finished jobs are logged to $STATE/jobcomp.log and kept in slurmctld's
# memory for an hour (scontrol show job). slurmd and so every job run at nice $SLURM_LOCAL_NICE
# (default 19), so a test never slows other work on the machine.
# Environment: SLURM_LOCAL_STATE (default /var/spool/slurm-local), SLURM_LOCAL_NICE.
set -euo pipefail

STATE=${SLURM_LOCAL_STATE:-/var/spool/slurm-local}
NICE=${SLURM_LOCAL_NICE:-19}
CONF=/etc/slurm/slurm.conf
MARK="# written by pegrl scripts/slurm-local.sh"
MUNGE_PID=/run/munge/munged.pid

say() { echo "slurm-local: $*"; }
die() { echo "slurm-local: $*" >&2; exit 1; }

install_if_missing() {
    if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sbatch >/dev/null \
        && command -v munged >/dev/null; then
        return
    fi
    say "installing slurm-wlm and munge (apt-get)"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends slurm-wlm munge
}

write_config() {
    if [[ -e $CONF ]] && ! grep -qF "$MARK" "$CONF"; then
        die "$CONF exists and was not written by this script: not overwriting it"
    fi
    local node
    # NodeName=vm CPUs=2 Boards=1 SocketsPerBoard=1 CoresPerSocket=2 ThreadsPerCore=1 RealMemory=24105
    node=$(slurmd -C | head -n 1)
    [[ $node == NodeName=* ]] || die "slurmd -C printed no node line: $node"
    node=${node%% UpTime=*}
    mkdir -p "$STATE/ctld" "$STATE/d" "$STATE/log" /etc/slurm
    cat > "$CONF" <<EOF
$MARK (one node, this host, for tests)
ClusterName=local
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
MailProg=/bin/true
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$STATE/jobcomp.log
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
DefMemPerCPU=1024
PropagatePrioProcess=0
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/d
SlurmctldPidFile=$STATE/slurmctld.pid
SlurmdPidFile=$STATE/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ReturnToService=2
KillWait=60
MinJobAge=3600
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
    say "wrote $CONF ($node)"
}

alive() { [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

start_munge() {
    if alive "$MUNGE_PID"; then return; fi
    if [[ ! -s /etc/munge/munge.key ]]; then
        mungekey --create --keyfile=/etc/munge/munge.key
    fi
    chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key
    mkdir -p /run/munge /var/lib/munge /var/log/munge
    chown munge:munge /run/munge /var/lib/munge /var/log/munge
    chmod 755 /run/munge
    runuser -u munge -- /usr/sbin/munged
    munge -n | unmunge >/dev/null || die "munge does not work (see /var/log/munge/munged.log)"
    say "munged running (pid $(cat "$MUNGE_PID"))"
}

start() {
    [[ $(id -u) == 0 ]] || die "needs root"
    install_if_missing
    write_config
    start_munge
    if ! alive "$STATE/slurmctld.pid"; then
        slurmctld
        say "slurmctld started (log $STATE/log/slurmctld.log)"
    fi
    if ! alive "$STATE/slurmd.pid"; then
        nice -n "$NICE" slurmd
        say "slurmd started at nice $NICE (log $STATE/log/slurmd.log)"
    fi
    local state=""
    for _ in $(seq 60); do
        state=$(sinfo -h -N -o %T 2>/dev/null | head -n 1 || true)
        [[ $state == idle || $state == mixed || $state == allocated ]] && break
        sleep 1
    done
    sinfo -N -o "%N %T %c %m %P"
    if [[ $state != idle && $state != mixed && $state != allocated ]]; then
        # A node left down by an earlier run comes back with an explicit resume.
        scontrol update nodename="$(hostname -s)" state=resume 2>/dev/null || true
        sleep 2
        state=$(sinfo -h -N -o %T | head -n 1)
        [[ $state == idle ]] || die "node is '$state', not idle: see $STATE/log/"
    fi
    say "ready: node $(hostname -s) $state"
}

stop() {
    if alive "$STATE/slurmctld.pid" && [[ -n $(squeue -h -o %i 2>/dev/null) ]]; then
        say "cancelling the jobs still queued or running:"
        squeue -o "%.18i %.20j %.8T %.10M"
        scancel --full --state=PENDING,RUNNING,SUSPENDED,REQUEUED "--user=$(id -un)" || true
        for _ in $(seq 90); do
            [[ -z $(squeue -h -o %i 2>/dev/null) ]] && break
            sleep 1
        done
    fi
    local f pid
    for f in "$STATE/slurmd.pid" "$STATE/slurmctld.pid" "$MUNGE_PID"; do
        if alive "$f"; then
            pid=$(cat "$f")
            kill -TERM "$pid"
            for _ in $(seq 30); do kill -0 "$pid" 2>/dev/null || break; sleep 1; done
            say "stopped $(basename "$f" .pid) (pid $pid)"
        fi
    done
}

case ${1:-start} in
    start) start ;;
    stop) stop ;;
    status) sinfo -N -o "%N %T %c %m %P"; squeue -o "%.18i %.20j %.8T %.10M %.6D %R" ;;
    *) die "usage: scripts/slurm-local.sh [start|status|stop]" ;;
esac
