#!/usr/bin/env bash
# One-shot set-up on a fresh Debian machine (run as root, from the repository root):
# system packages (SuiteSparse headers for scikit-sparse, a compiler), then the
# project and its Python dependencies. Safe to run again: it skips what is there.
set -euo pipefail
cd "$(dirname "$0")/.."

need_apt=()
command -v gcc >/dev/null 2>&1 || need_apt+=(build-essential)
[ -f /usr/include/suitesparse/cholmod.h ] || need_apt+=(libsuitesparse-dev)
if ! command -v python >/dev/null 2>&1 && ! command -v python3 >/dev/null 2>&1; then
  need_apt+=(python3 python3-dev python3-pip python-is-python3)
elif ! command -v python >/dev/null 2>&1; then
  need_apt+=(python-is-python3)
fi
if ! python3 -m pip --version >/dev/null 2>&1; then need_apt+=(python3-pip python3-dev); fi
# the plain-install check of .ci/run makes a virtual environment
if ! python3 -c "import ensurepip, venv" >/dev/null 2>&1; then need_apt+=(python3-venv); fi
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: apt-get install ${need_apt[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi

# Debian's own Python refuses system-wide pip installs (PEP 668); this machine is the
# project's, so allow them.
export PIP_BREAK_SYSTEM_PACKAGES=1 PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1
# scikit-sparse 0.5 needs SuiteSparse 7; Debian 12 ships 5.12, which 0.4.16 builds against.
python -m pip install -q "scikit-sparse==0.4.16"
python -m pip install -q -e ".[test,dask,cholmod,xarray,opensees,sensitivity]"
python -c "import sksparse.cholmod, numba, h5py, xarray, SALib; print('setup: ok (CHOLMOD, numba, h5py, xarray, SALib importable)')"
