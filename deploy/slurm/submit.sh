#!/usr/bin/env bash
# Submit the multi-seed study to Slurm (docs/cluster.md), from the project root:
#
#   deploy/slurm/submit.sh SEEDS DIR          e.g. deploy/slurm/submit.sh 0-4 runs/seeds
#
# SEEDS is a Slurm array range (0-4, 0,2,7, 0-9%4 for at most 4 at once); DIR the study folder
# (DIR/seedS/NAME.mpk, DIR/logs/). Four submissions:
#   1. UR5e array         ur5e, task S = seed S
#   2. Panda array        panda, independent of the others
#   3. fine-tune array    panda_from_ur5e, --dependency=aftercorr:<1>: task S starts when UR5e
#                         task S has finished OK (it starts from DIR/seedS/ur5e.best.mpk)
#   4. report             `pegrl study --collect DIR --out DIR` (seeds.{md,json,png} in DIR), --dependency=afterok:<1>:<2>:<3>
# Jobs 3 and 4 carry --kill-on-invalid-dep=yes: a failed run cancels what waits on it instead of
# leaving it pending for ever. Running submit.sh again on the same DIR resumes every run (a
# finished one trains 0 steps), so it is also the way to continue after a failure.
#
# Environment:
#   PEGRL             the binary, relative to the project root or absolute (target/release/pegrl)
#   PEGRL_TRAIN_ARGS  extra `pegrl train` flags for all three runs, e.g. for a test:
#                     "--steps 600 --eval-every 300 --eval-episodes 2 --demos 2 --checkpoint-every 300"
#   SBATCH_ARGS       extra sbatch flags for all four jobs (--partition=..., --account=...,
#                     --time=08:00:00, --qos=...); they override the #SBATCH lines
#   COLLECT_ARGS      extra flags for `pegrl study --collect`
# Prints the four job ids and appends them to DIR/logs/jobs.txt.
set -euo pipefail

[[ $# -eq 2 ]] || { echo "usage: deploy/slurm/submit.sh SEEDS DIR   (e.g. 0-4 runs/seeds)" >&2; exit 2; }
seeds=$1 dir=$2
[[ -d configs/recipes && -f deploy/slurm/study.sbatch ]] \
    || { echo "submit.sh: run it from the project root" >&2; exit 2; }
[[ $seeds =~ ^[0-9,%-]+$ ]] || { echo "submit.sh: SEEDS '$seeds' is no array range (0-4, 0,2,7)" >&2; exit 2; }
pegrl=${PEGRL:-target/release/pegrl}
[[ -x $pegrl ]] || { echo "submit.sh: binary $pegrl not found or not executable (set PEGRL)" >&2; exit 2; }
for name in ur5e panda panda_from_ur5e; do
    [[ -f configs/recipes/$name.toml ]] || { echo "submit.sh: configs/recipes/$name.toml missing" >&2; exit 2; }
done
command -v sbatch >/dev/null || { echo "submit.sh: sbatch not found" >&2; exit 2; }

mkdir -p "$dir/logs"   # Slurm creates no folder for --output: a missing one fails the job
dir=$(cd "$dir" && pwd)
root=$PWD
# shellcheck disable=SC2206  # word splitting intended: flag lists
extra_sbatch=(${SBATCH_ARGS:-})
# shellcheck disable=SC2206
train_args=(${PEGRL_TRAIN_ARGS:-})
# shellcheck disable=SC2206
collect_args=(${COLLECT_ARGS:-})
common=(--parsable --chdir="$root" --export="ALL,PEGRL=$pegrl,PEGRL_TRAIN_ARGS=")

# submit NAME [sbatch flags...]: one array of study.sbatch; prints the array job id
submit() {
    local name=$1 id
    shift
    id=$(sbatch "${common[@]}" --array="$seeds" --job-name="pegrl-$name" \
        --output="$dir/logs/$name-seed%a.log" "$@" "${extra_sbatch[@]}" \
        deploy/slurm/study.sbatch "$name" "$dir" "${train_args[@]}")
    echo "${id%%;*}"
}

ur5e=$(submit ur5e)
panda=$(submit panda)
finetune=$(submit panda_from_ur5e --dependency="aftercorr:$ur5e" --kill-on-invalid-dep=yes)
collect=$(sbatch "${common[@]}" --job-name=pegrl-collect --output="$dir/logs/collect.log" \
    --open-mode=append --ntasks=1 --cpus-per-task=1 --mem=4G --time=02:00:00 \
    --dependency="afterok:$ur5e:$panda:$finetune" --kill-on-invalid-dep=yes "${extra_sbatch[@]}" \
    --wrap="echo \"== \$(date -Is) job \$SLURM_JOB_ID: $pegrl study --collect $dir --out $dir ${collect_args[*]}\"; exec \"$pegrl\" study --collect \"$dir\" --out \"$dir\" ${collect_args[*]}")
collect=${collect%%;*}

{
    echo "$(date -Is) seeds $seeds dir $dir pegrl $pegrl train_args '${train_args[*]}' sbatch_args '${extra_sbatch[*]}'"
    echo "  ur5e $ur5e  panda $panda  panda_from_ur5e $finetune (aftercorr:$ur5e)  collect $collect (afterok)"
} >> "$dir/logs/jobs.txt"
echo "ur5e array:            $ur5e"
echo "panda array:           $panda"
echo "panda_from_ur5e array: $finetune  (task S after ur5e task S: aftercorr)"
echo "collect:               $collect  (after all three arrays: afterok)"
echo "logs: $dir/logs/   queue: squeue -u $(id -un)"
