#!/usr/bin/env bash
# Regenerate docs/results.md (and docs/princeton.png) from the real-data
# manifest: every experiment of the paper we can run on ../shared/data
# (Tables 1, 2 with its hybrid rows, and 3), and the right-map table: the
# share of pairs free of flips and gross errors from the paper's single start
# (the first start of each default run, no second run needed) and with the
# default options, with the confidence verdicts.
# Usage: scripts/results.sh   (ISOCORR_DATA selects the data folder)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
out=target/eval-paper
rm -rf "$out"
./target/release/isocorr eval manifests/paper.csv --out "$out" --quiet
cp "$out/summary.md" docs/results.md
cp "$out/princeton.png" docs/princeton.png
echo "wrote docs/results.md and docs/princeton.png"
