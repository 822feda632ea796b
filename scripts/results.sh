#!/usr/bin/env bash
# Regenerate docs/results.md (and docs/princeton.png) from the real-data
# manifest: every experiment of the paper we can run on ../shared/data
# (Tables 1, 2 with its hybrid rows, and 3), and the right-map table: the
# share of pairs free of flips and gross errors from the paper's single start
# (the first start of each default run, no second run needed) and with the
# default options, with the confidence verdicts; and pyFM's dense maps beside
# ours, scored with the same measures (its rows, times and curve).
# Usage: scripts/results.sh   (ISOCORR_DATA selects the data folder;
#   PYFM_OUT the folder of pyFM's maps [default: target/peer-pyfm]; pairs
#   already there are not run again; NO_PEERS=1 leaves pyFM out)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
out=target/eval-paper
rm -rf "$out"
peers=()
if [[ -z "${NO_PEERS:-}" ]]; then
    pyfm_out="${PYFM_OUT:-target/peer-pyfm}"
    # pyFM takes about a minute a pair: let everything else go first
    nice -n 19 peers/pyfm/run.sh manifests/paper.csv --out "$pyfm_out" --smallest-first ||
        echo "results.sh: some pyFM pairs failed; eval reports them" >&2
    peers=(--peer "pyfm=$pyfm_out")
fi
status=0
./target/release/isocorr eval manifests/paper.csv --out "$out" --quiet "${peers[@]}" || status=$?
cp "$out/summary.md" docs/results.md
cp "$out/princeton.png" docs/princeton.png
echo "wrote docs/results.md and docs/princeton.png"
exit "$status"
