#!/usr/bin/env bash
# Regenerate docs/results.md (and docs/princeton.png) from the real-data
# manifest: every experiment of the paper we can run on ../shared/data
# (Tables 1, 2 with its hybrid rows, and 3).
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
