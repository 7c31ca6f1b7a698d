#!/usr/bin/env bash
# The standard install works as it stands: a fresh virtual environment, plain
# `pip install .` (no extras: no scikit-sparse, no xarray, no OpenSeesPy), then a short run.
# Run by .ci/run after the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
venv=$(mktemp -d)
trap 'rm -rf "$venv"' EXIT
python -m venv "$venv"
"$venv/bin/python" -m pip install -q --disable-pip-version-check "$root"
cd "$venv"  # away from the source tree: the installed package is what runs
"$venv/bin/python" -m studies.run --config "$root/data/paper.toml" \
  --set solver.t_end=0.2 --set mesh.elements_per_span=8 --out "$venv/plain.h5" --quiet
"$venv/bin/python" -c "import importlib.util as u; assert u.find_spec('sksparse') is None; print('plain install: ok (no scikit-sparse)')"
