#!/usr/bin/env bash
# Set up pyFM in its own virtual environment (peers/pyfm/.venv, the pinned
# versions of requirements.txt; once), then run it on an isocorr manifest:
#   peers/pyfm/run.sh MANIFEST --out OUT [--data DIR] [--only a,b] [--force]
# Pairs already done in OUT are skipped. See run.py for what is written.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="$here/.venv"
stamp="$venv/.requirements"
if [[ ! -x "$venv/bin/python" ]] || ! cmp -s "$here/requirements.txt" "$stamp"; then
    echo "pyfm: setting up $venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt"
    cp "$here/requirements.txt" "$stamp"
fi
exec "$venv/bin/python" -u "$here/run.py" "$@"
