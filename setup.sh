#!/usr/bin/env bash
# Set up granjet from nothing: the LIGGGHTS engine and Slurm (Debian packages), a virtual environment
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

# Slurm and munge (Debian's slurm-wlm: slurmctld, slurmd, slurm-client) for the tests that
# submit to a one-node cluster (tests/slurm/cluster.sh starts it; the `slurm` marker)
if ! command -v slurmd >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
    if command -v apt-get >/dev/null 2>&1; then
        SUDO=""
        [ "$(id -u)" -eq 0 ] || SUDO="sudo"
        echo "setup: installing Slurm and munge (apt-get install slurmctld slurmd slurm-client munge)"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
            slurmctld slurmd slurm-client munge >/dev/null
    else
        echo "setup: warning: no apt-get; the slurm tests need slurm-wlm and munge" >&2
    fi
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"
.venv/bin/python -c "import granjet.runtime.lammps as m; print('setup: LAMMPS', m.lammps_version())"
echo "setup: done; granjet is at .venv/bin/granjet"
