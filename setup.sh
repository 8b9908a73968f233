#!/usr/bin/env bash
# Set up granjet from nothing: the LIGGGHTS engine (Debian package), a virtual environment
# at .venv with LAMMPS (PyPI wheel, MPI included), MDAnalysis and the rest, and granjet
# itself (editable). Safe to run again.
set -euo pipefail
cd "$(dirname "$0")"

if ! command -v liggghts >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1; then
        SUDO=""
        [ "$(id -u)" -eq 0 ] || SUDO="sudo"
        echo "setup: installing LIGGGHTS (apt-get install liggghts)"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq liggghts >/dev/null
    else
        echo "setup: warning: no apt-get; install LIGGGHTS yourself to use engine = \"liggghts\"" >&2
    fi
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"
.venv/bin/python -c "import granjet.runtime.lammps as m; print('setup: LAMMPS', m.lammps_version())"
echo "setup: done; granjet is at .venv/bin/granjet"
