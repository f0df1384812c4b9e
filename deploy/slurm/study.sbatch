#!/usr/bin/env bash
# One training of the multi-seed study per array task: the array index is the seed.
#
#   sbatch --array=0-4 --chdir="$PWD" --output=DIR/logs/NAME-seed%a.log \
#          deploy/slurm/study.sbatch NAME DIR [extra `pegrl train` flags...]
#
# NAME is a recipe in configs/recipes/ (ur5e, panda, panda_from_ur5e); DIR the study folder.
# deploy/slurm/submit.sh submits the whole study (the three arrays and the report) this way.
# The job runs from the project root (--chdir): the binary is $PEGRL, default target/release/pegrl.
# Extra train flags: the arguments after DIR, then $PEGRL_TRAIN_ARGS (split on whitespace).
#
# Task S runs, from the project root:
#   $PEGRL train --recipe configs/recipes/NAME.toml --seed S --out DIR/seedS/NAME.mpk --quiet
# plus --resume when DIR/seedS/NAME.mpk exists (a requeued or resubmitted task continues its run;
# a finished run resumes to 0 more steps and exits 0), else for panda_from_ur5e
# --init DIR/seedS/ur5e.best.mpk (the UR5e run's agent selected by validation). pegrl refuses
# --resume together with --init, and a resumed run keeps its own weights, so --init is given to
# the first start only.
#
# Stops, all of which end in a resumable checkpoint set:
# - preemption, `scontrol requeue`, `scancel`: slurmd sends SIGTERM to every process of the job,
#   pegrl among them; pegrl finishes its step, writes a complete set and exits 143 (KillWait, 30 s
#   by default, is the time it has before SIGKILL). The script ignores that SIGTERM itself and
#   does not pass it on: a second signal would stop pegrl at once, without the new checkpoint.
#   A preempted or requeued task is started again by Slurm (--requeue) and resumes.
# - the time limit: 120 s before it, Slurm sends SIGUSR1 to this script alone (--signal=B:USR1);
#   the script sends SIGTERM to pegrl, waits for its checkpoint, then requeues its own task
#   (`scontrol requeue`), which resumes in a new allocation. The task never ends "COMPLETED"
#   that way, so the dependent jobs wait for the real end.
# Exit code: pegrl's (0 done, 2 bad input, 3 diverged, 143 stopped by SIGTERM).
#
#SBATCH --job-name=pegrl-study
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@120
set -uo pipefail

usage() { echo "usage: sbatch --array=SEEDS [...] deploy/slurm/study.sbatch NAME DIR [train flags...]" >&2; exit 2; }
[[ $# -ge 2 ]] || usage
name=$1 dir=$2
shift 2
seed=${SLURM_ARRAY_TASK_ID:-${SEED:-}}
[[ $seed =~ ^[0-9]+$ ]] || { echo "study.sbatch: no seed (run as an array task, or set SEED)" >&2; exit 2; }
recipe=configs/recipes/$name.toml
[[ -f $recipe ]] || { echo "study.sbatch: no recipe $recipe in $PWD (run from the project root: sbatch --chdir)" >&2; exit 2; }
pegrl=${PEGRL:-target/release/pegrl}
[[ -x $pegrl ]] || { echo "study.sbatch: binary $pegrl not found or not executable (set PEGRL)" >&2; exit 2; }

run=$dir/seed$seed
out=$run/$name.mpk
mkdir -p "$run"
args=(train --recipe "$recipe" --seed "$seed" --out "$out" --quiet)
if [[ -e $out ]]; then
    args+=(--resume)
elif [[ $name == panda_from_ur5e ]]; then
    init=$run/ur5e.best.mpk
    [[ -s $init ]] || { echo "study.sbatch: $init missing: the UR5e run of seed $seed has not finished" >&2; exit 2; }
    args+=(--init "$init")
fi
args+=("$@")
# shellcheck disable=SC2206  # word splitting intended: a flag list
[[ -n ${PEGRL_TRAIN_ARGS:-} ]] && args+=(${PEGRL_TRAIN_ARGS})

echo "== $(date -Is) job ${SLURM_JOB_ID:-none} (array ${SLURM_ARRAY_JOB_ID:-none}_${SLURM_ARRAY_TASK_ID:-none})" \
    "restart ${SLURM_RESTART_COUNT:-0} on ${SLURMD_NODENAME:-$(hostname)}: $pegrl ${args[*]}"

child=
timelimit=0
# shellcheck disable=SC2317  # trap handlers, called by bash
on_usr1() {
    timelimit=1
    echo "== $(date -Is) time limit near: SIGTERM to pegrl (pid $child), then requeue"
    [[ -n $child ]] && kill -TERM "$child" 2>/dev/null
}
# shellcheck disable=SC2317
on_term() {
    if [[ -n $child ]] && kill -0 "$child" 2>/dev/null; then
        echo "== $(date -Is) SIGTERM from Slurm (preemption, requeue or cancel): pegrl checkpoints"
    else
        echo "== $(date -Is) SIGTERM from Slurm: the allocation ends"
    fi
}
trap on_usr1 USR1
trap on_term TERM

"$pegrl" "${args[@]}" &
child=$!
# A trap interrupts `wait`; wait again until pegrl has really exited, then take its status.
while kill -0 "$child" 2>/dev/null; do wait "$child"; done
wait "$child"
rc=$?
echo "== $(date -Is) pegrl exited $rc"

if [[ $timelimit == 1 && $rc == 143 && -n ${SLURM_JOB_ID:-} ]]; then
    if scontrol requeue "$SLURM_JOB_ID"; then
        echo "== $(date -Is) requeued job $SLURM_JOB_ID; it resumes from the checkpoint"
        # Slurm ends this allocation now; exiting first must not look like success.
        sleep 600 &
        wait $! 2>/dev/null
    else
        echo "== $(date -Is) scontrol requeue failed: resubmit (submit.sh) to resume" >&2
    fi
fi
exit "$rc"
