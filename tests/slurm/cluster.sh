#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests (`slurm` marker) and by hand:
#
#     tests/slurm/cluster.sh start DIR [CPUS]   # munged, slurmctld, slurmd; waits for the node
#     export SLURM_CONF=DIR/slurm.conf          # then sbatch, squeue, scontrol talk to it
#     tests/slurm/cluster.sh stop DIR           # stops the three daemons it started
#
# Everything (config, munge key and socket, state, logs, pid files) lives under DIR: no
# /etc file is read or changed, no systemd is needed (the daemons run in the background,
# started directly). Needs root (slurmd starts jobs as their user) and Debian's slurm-wlm
# and munge (setup.sh installs them). No cgroups: proctrack/linuxproc, task/none. The
# partition "short" has this host with CPUS cores (default 2); jobs may be requeued.
set -euo pipefail

cmd=${1:?usage: cluster.sh start|stop|status DIR [CPUS]}
dir=$(realpath -m "${2:?usage: cluster.sh start|stop|status DIR [CPUS]}")
cpus=${3:-2}
node=$(hostname -s)

free_port() {
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

stop() {
    # the daemons this script started (their pid files), newest first; SIGTERM, then SIGKILL
    local name pid
    # first the jobs still there (their slurmstepd would outlive slurmd), while the
    # controller can cancel them
    if [ -f "$dir/slurmctld.pid" ] && kill -0 "$(cat "$dir/slurmctld.pid")" 2>/dev/null; then
        SLURM_CONF="$dir/slurm.conf" scancel --full --quiet --user=root 2>/dev/null || true
        for _ in $(seq 100); do
            [ -z "$(SLURM_CONF="$dir/slurm.conf" squeue -h -t R,CG 2>/dev/null)" ] && break
            sleep 0.2
        done
    fi
    for name in slurmd slurmctld munged; do
        [ -f "$dir/$name.pid" ] || continue
        pid=$(cat "$dir/$name.pid")
        if kill -0 "$pid" 2>/dev/null; then
            kill -TERM "$pid" 2>/dev/null || true
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -KILL "$pid" 2>/dev/null || true
        fi
        rm -f "$dir/$name.pid"
    done
}

case "$cmd" in
start)
    [ "$(id -u)" -eq 0 ] || { echo "cluster.sh: must run as root (slurmd)" >&2; exit 1; }
    for exe in munged slurmctld slurmd sbatch; do
        command -v "$exe" >/dev/null || { echo "cluster.sh: $exe missing: apt-get install slurm-wlm munge" >&2; exit 1; }
    done
    mkdir -p "$dir"/{state,spool,log}
    chmod 700 "$dir"
    # munge: its own key and socket
    dd if=/dev/urandom of="$dir/munge.key" bs=1024 count=1 status=none
    chmod 400 "$dir/munge.key"
    munged --force --key-file="$dir/munge.key" --socket="$dir/munge.socket" \
        --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munged.seed"
    ctld_port=$(free_port); slurmd_port=$(free_port)
    cat > "$dir/slurm.conf" <<CONF
ClusterName=granjet-test
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
# cred_expire: a requeued job waits this long before it starts again (default 120 s)
AuthInfo=socket=$dir/munge.socket,cred_expire=10
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.txt
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
# look for jobs to start every 5 s (a requeued job is eligible again cred_expire after)
SchedulerParameters=bf_interval=5,sched_interval=5
MpiDefault=none
ReturnToService=2
JobRequeue=1
# finished jobs stay visible to scontrol for 10 min
MinJobAge=600
KillWait=10
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=60
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=short Nodes=$node Default=YES MaxTime=60 State=UP OverSubscribe=NO
CONF
    export SLURM_CONF="$dir/slurm.conf"
    slurmctld -i -f "$SLURM_CONF"     # -i: ignore any state a previous start left
    slurmd -f "$SLURM_CONF" -N "$node"
    # the node idle (slurmd registered): up to 60 s
    for _ in $(seq 120); do
        state=$(sinfo -h -n "$node" -o %t 2>/dev/null || true)
        case "$state" in idle*) echo "cluster.sh: node $node idle ($cpus CPUs), SLURM_CONF=$SLURM_CONF"; exit 0;; esac
        sleep 0.5
    done
    echo "cluster.sh: node $node not idle after 60 s (state '${state:-?}'); logs in $dir/log" >&2
    tail -n 20 "$dir"/log/*.log >&2 || true
    stop
    exit 1
    ;;
stop) stop ;;
status) SLURM_CONF="$dir/slurm.conf" sinfo; SLURM_CONF="$dir/slurm.conf" squeue ;;
*) echo "usage: cluster.sh start|stop|status DIR [CPUS]" >&2; exit 2 ;;
esac
