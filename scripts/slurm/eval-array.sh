#!/usr/bin/env bash
# One shard of `isocorr eval` per Slurm array task, then one merge.
#
#   jid=$(sbatch --parsable --array=1-8 scripts/slurm/eval-array.sh MANIFEST OUT [EVAL OPTIONS...])
#   sbatch --dependency=afterany:$jid scripts/slurm/eval-array.sh --merge OUT
#
# Task K of N (K from SLURM_ARRAY_TASK_ID, counted from SLURM_ARRAY_TASK_MIN,
# N = SLURM_ARRAY_TASK_COUNT; a contiguous --array range only, no step or
# list) runs `isocorr eval MANIFEST --shard K/N --resume`
# into OUT/shard-K (rows i with i % N == K - 1, manifest order), with
# --threads SLURM_CPUS_PER_TASK when set. `--merge OUT` joins every
# OUT/shard-* into OUT/merged: the summary.csv, summary.md and pairs/ of one
# unsharded run (docs/scale-out.md). afterany, not afterok: a shard with a
# failed pair exits 3, and the merge still reports that pair; the merge
# itself refuses missing shards. A requeued or re-submitted task resumes
# (finished pairs are kept). ISOCORR names the binary (default: isocorr on
# PATH). Without Slurm, set the variables by hand:
#   SLURM_ARRAY_TASK_ID=2 SLURM_ARRAY_TASK_COUNT=3 scripts/slurm/eval-array.sh m.csv out
#SBATCH --job-name=isocorr-eval
#SBATCH --cpus-per-task=2
#SBATCH --output=isocorr-eval-%A_%a.log
set -euo pipefail
isocorr=${ISOCORR:-isocorr}
usage="usage: $0 MANIFEST OUT [EVAL OPTIONS...] (as an array task) | $0 --merge OUT"
if [ "${1:-}" = "--merge" ]; then
  out=${2:?$usage}
  shopt -s nullglob
  shards=("$out"/shard-*)
  if [ ${#shards[@]} -eq 0 ]; then
    echo "$0: no $out/shard-* folders to merge" >&2
    exit 2
  fi
  exec "$isocorr" eval-merge "${shards[@]}" --out "$out/merged"
fi
manifest=${1:?$usage}
out=${2:?$usage}
shift 2
: "${SLURM_ARRAY_TASK_ID:?not an array task: submit with sbatch --array=1-N, or set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT}"
: "${SLURM_ARRAY_TASK_COUNT:?SLURM_ARRAY_TASK_COUNT is not set (an array of N tasks sets it to N)}"
k=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-1} + 1))
n=$SLURM_ARRAY_TASK_COUNT
threads=()
if [ -n "${SLURM_CPUS_PER_TASK:-}" ]; then
  threads=(--threads "$SLURM_CPUS_PER_TASK")
fi
exec "$isocorr" "${threads[@]}" eval "$manifest" --out "$out/shard-$k" --shard "$k/$n" --resume --quiet "$@"
