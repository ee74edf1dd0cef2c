#!/usr/bin/env bash
# One trial of a biplane batch manifest per Slurm array task (docs/SCALING.md).
#
#   sbatch --array=0-99%20 scripts/slurm/track_array.sh /lab/trials/batch.json
#
# Task k runs `biplane batch MANIFEST --trial k`: trials[k] of the manifest, on the task's
# cores. Its pose CSV (the trial's "out") is written frame by frame; when the task is
# preempted and requeued (--requeue), the next run resumes it, and a finished trial is
# skipped, so rerunning the whole array is safe. The exit status is non-zero when the trial
# failed, and Slurm marks that task FAILED.
#
# Environment: BIPLANE, the biplane binary (default: biplane on PATH; the headless build,
# `cargo build --release --no-default-features`, is enough); BIPLANE_BACKEND, the DRR
# backend (default cpu; gpu or auto on a GPU node, see docs/SCALING.md).
#
#SBATCH --job-name=biplane-track
#SBATCH --cpus-per-task=4
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=biplane-track-%A_%a.log
set -euo pipefail

manifest=${1:?usage: track_array.sh MANIFEST.json (submitted with sbatch --array=0-N)}
task=${SLURM_ARRAY_TASK_ID:?SLURM_ARRAY_TASK_ID is not set: submit with sbatch --array=0-N}
biplane=${BIPLANE:-biplane}

# Rayon uses the cores Slurm gave this task, not every core of the node.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

echo "task ${SLURM_ARRAY_JOB_ID:-?}_${task} on $(hostname), restart ${SLURM_RESTART_COUNT:-0}, ${RAYON_NUM_THREADS} thread(s)" >&2
exec "$biplane" batch "$manifest" --trial "$task" --jobs 1 --backend "${BIPLANE_BACKEND:-cpu}"
