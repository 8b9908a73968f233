"""Changes since ``BEFORE`` changed no output: the code then and now, run on the same
configs, write the same dumps and fields, and decks that differ only in their comments.

``BEFORE`` is the last commit before the decks' comments were reworded to name today's
modules (they named the flat package's); until then it was the flat package's last
commit (fe010fe), which checked the layout by stage. Its code is taken from git into a
temporary directory and run there (with its own ``inputs/``) beside today's code, both on
the same packing cache:

* the small example, simulated and analysed by both: config.toml, the packing's pieces,
  every dump frame and target.csv the same bytes; the set-up deck the same but for
  reworded comments (:data:`CHANGED`); run.json the same keys and values (but the commit
  in the provenance and the packing's wall time); the ledger the same but for its
  wall-clock column; fields.h5 the same datasets;
* the built-in default, prepared by both and written as a ``granjet deck`` directory:
  the same decks but for the comments, batch script, pieces and run.json.

A change that means to alter the decks or the physics moves ``BEFORE`` to the commit
before it, in the same commit, and says so.
"""

from __future__ import annotations

import difflib
import json
import os
import re
import subprocess
import sys
import tarfile
from io import BytesIO
from pathlib import Path

import h5py
import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
#: the last commit before the decks' comments named today's modules
BEFORE = "8343cf0"
#: the deck lines changed since BEFORE: comments and the text of a printed message (they
#: named the flat package's modules)
CHANGED = re.compile(r'^\s*(#|"print ).*$')

pytestmark = [pytest.mark.lammps, pytest.mark.slow]

#: runs granjet of the checkout at sys.argv[1] (not the installed one: the editable
#: install's finder is dropped, so its inputs/ are the checkout's own)
RUNNER = """
import sys
sys.meta_path = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path.insert(0, sys.argv[1])
import granjet
assert granjet.__file__.startswith(sys.argv[1]), granjet.__file__
from granjet.cli{cli} import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.fixture(scope="module")
def before(tmp_path_factory) -> Path:
    """The code of ``BEFORE``, unpacked."""
    out = tmp_path_factory.mktemp("before")
    archive = subprocess.run(["git", "-C", str(REPO), "archive", BEFORE, "granjet", "inputs"],
                             capture_output=True)
    if archive.returncode != 0:
        pytest.skip(f"commit {BEFORE} is not in this clone (a shallow clone?): "
                    f"{archive.stderr.decode().strip()}")
    with tarfile.open(fileobj=BytesIO(archive.stdout)) as tar:
        tar.extractall(out, filter="data")
    return out


def _granjet(code_dir: Path, cli: str, *args, cwd: Path, cache: Path) -> None:
    # each side makes its own packings: the protocol is compared too, not only its cache
    env = {**os.environ, "GRANJET_CACHE": str(cache)}
    proc = subprocess.run([sys.executable, "-c", RUNNER.format(cli=cli), str(code_dir),
                           *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=1200, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]


def _runs(before: Path, tmp: Path, *args) -> tuple[Path, Path]:
    """``granjet ARGS --out DIR`` with the code before and after: the two run
    directories."""
    old, new = tmp / "before", tmp / "after"
    _granjet(before, ".main", *args, "--out", old, cwd=tmp, cache=tmp / "cache-before")
    _granjet(REPO, ".main", *args, "--out", new, cwd=tmp, cache=tmp / "cache-after")
    return old, new


def _same_bytes(old: Path, new: Path, pattern: str) -> int:
    names = sorted(p.relative_to(old) for p in old.glob(pattern))
    assert names == sorted(p.relative_to(new) for p in new.glob(pattern)), pattern
    for name in names:
        assert (old / name).read_bytes() == (new / name).read_bytes(), name
    return len(names)


def _same_deck(old: Path, new: Path, pattern: str) -> int:
    """The decks the same but for reworded comments and messages (:data:`CHANGED`)."""
    names = sorted(p.relative_to(old) for p in old.glob(pattern))
    assert names == sorted(p.relative_to(new) for p in new.glob(pattern)), pattern
    for name in names:
        a = (old / name).read_text().splitlines()
        b = (new / name).read_text().splitlines()
        diff = difflib.SequenceMatcher(None, a, b, autojunk=False)
        for tag, i1, i2, j1, j2 in diff.get_opcodes():
            if tag == "equal":
                continue
            assert tag == "replace", (name, a[i1:i2], b[j1:j2])
            assert all(CHANGED.match(line) for line in a[i1:i2] + b[j1:j2]), (name, b[j1:j2])
    return len(names)


def _same_record(old: Path, new: Path) -> None:
    a = json.loads((old / "run.json").read_text())
    b = json.loads((new / "run.json").read_text())
    for rec in (a, b):  # what differs between two runs of the same code too
        rec["provenance"]["versions"].pop("granjet_commit")
        rec["packing"]["protocol"].pop("wall_time")
    assert list(a) == list(b) and a == b


def test_small_run_is_unchanged(before, tmp_path):
    old, new = _runs(before, tmp_path, "run", "small")
    assert _same_bytes(old, new, "config.toml") == 1
    assert _same_deck(old, new, "in.jet.lmp") == 1
    assert _same_bytes(old, new, "tile.*.data") >= 2
    assert _same_bytes(old, new, "dumps/*") >= 20
    assert _same_bytes(old, new, "target.csv") == 1
    _same_record(old, new)
    ledgers = [np.genfromtxt(d / "ledger.csv", delimiter=",", names=True) for d in (old, new)]
    for name in ledgers[0].dtype.names:
        if name != "wall_seconds":
            assert np.array_equal(ledgers[0][name], ledgers[1][name], equal_nan=True), name
    with h5py.File(old / "fields.h5") as fa, h5py.File(new / "fields.h5") as fb:
        names = []
        fa.visit(names.append)
        compared = 0
        for name in names:
            if isinstance(fa[name], h5py.Dataset):
                assert np.array_equal(fa[name][()], fb[name][()], equal_nan=True), name
                compared += 1
        assert compared >= 20
    numbers = [json.loads((d / "summary.json").read_text())["analysis"] for d in (old, new)]
    # Psi0 and the exit speed come from the sheets' momentum flux now; the estimator that
    # gave them before is psi0_region (and the momentum closure's formula takes the new)
    renamed = {"psi0_deg": "psi0_region_deg", "psi0_err_deg": "psi0_region_err_deg",
               "exit_speed": "exit_speed_region"}
    for key in ("psi0_deg", "psi0_err_deg", "exit_speed", "temperature_warm",
                "feed_load_fraction", "euler_speed_rms", "budget_dissipation"):
        assert numbers[0][key] == numbers[1][renamed.get(key, key)], key


def test_default_deck_directory_is_unchanged(before, tmp_path):
    old, new = _runs(before, tmp_path, "deck")
    for pattern in ("config.toml", "run.sh", "tile.*.data"):
        assert _same_bytes(old, new, pattern) >= 1, pattern
    for pattern in ("in.jet.lmp", "in.resume.lmp"):
        assert _same_deck(old, new, pattern) == 1, pattern
    _same_record(old, new)
