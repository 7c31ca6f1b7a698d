#!/usr/bin/env bash
# The standard install works as it stands: a fresh virtual environment, plain
# `pip install .` (no extras: no scikit-sparse, no xarray, no OpenSeesPy), then short runs
# from an empty folder, where only the installed package (its shipped configs, the
# `cableloop` command) can serve them.
# Run by .ci/run after the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python -m venv "$tmp/venv"
bin="$tmp/venv/bin"
"$bin/python" -m pip install -q --disable-pip-version-check "$root"
mkdir "$tmp/empty"
cd "$tmp/empty"  # away from the source tree: the installed package is what runs
short=(--set solver.t_end=0.2 --set mesh.elements_per_span=8 --quiet)

version=$("$bin/python" -c "import tomllib, sys; print(tomllib.load(open(sys.argv[1], 'rb'))['project']['version'])" "$root/pyproject.toml")
test "$("$bin/cableloop" --version)" = "cableloop $version"
grep -q "^  convergence " <<<"$("$bin/cableloop" --help)"
grep -q "^usage: cableloop run " <<<"$("$bin/cableloop" run --help)"
# the default config (the paper's), shipped with the package
"$bin/cableloop" run --out x.h5 "${short[@]}" >/dev/null
# `python -m studies.X` stays the documented interface; a config by its shipped name, and
# by a path (the checkout's file)
"$bin/python" -m studies.run --config paper --out paper.h5 "${short[@]}" >/dev/null
"$bin/python" -m studies.run --config examples/tip_mass --set solver.t_end=0.05 --out tip.h5 \
  --quiet >/dev/null
"$bin/python" -m studies.run --config "$root/data/paper.toml" --out plain.h5 "${short[@]}" >/dev/null
# the installed copy ran, not the checkout
"$bin/python" -c "
import fem, studies
assert not fem.__file__.startswith('$root'), fem.__file__
assert not studies.__file__.startswith('$root'), studies.__file__
"
# a config name that is none of the shipped ones: one line, exit code 2
if "$bin/cableloop" run --config nowhere --out y.h5 2>err.txt; then exit 1; else test $? -eq 2; fi
grep -q "^error: config file not found: nowhere.*shipped: paper, examples/" err.txt
test ! -e y.h5
"$bin/python" -c "import importlib.util as u; assert u.find_spec('sksparse') is None; print('plain install: ok (no scikit-sparse; cableloop $version runs from any folder)')"
