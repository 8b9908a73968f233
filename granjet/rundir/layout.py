"""The run directory's contract: its file names, the ledger's columns, the keys of
``run.json`` the analysis reads, and ``summary.json``'s sections and how they merge.

The writers (:func:`granjet.deck.prepare.prepare`, both engines, ``granjet deck``) and the
readers (the analysis, :func:`granjet.open_run`, sweeps, replicas, the paper, the tests)
name these things through this module, so a run directory written by one is read by the others. The
names are what existing run directories hold on disk: renaming one here would orphan them.

A run directory holds::

    config.toml     the resolved config (what identifies the run)
    run.json        the run record (granjet.rundir.record.RunRecord): what prepare derived
                    (steps, cadences, packing pieces, box, ...) and ``status``
    tile.<k>.data   the pieces of the jet's packing
    in.jet.lmp      the LAMMPS set-up deck
    ledger.csv      one row per chunk, LEDGER_COLUMNS
    target.csv      one row per chunk: the step, then the load on each target strip
    dumps/          one file per frame in the averaging window, in the config's
                    output.dump_format: dump.<step>.txt (text), dump.<step>.txt.gz
                    (gzip), dump.<step>.bin (LAMMPS binary); granjet.dumps reads them
    energy_probe.json (LAMMPS, slip) the contacts' dissipation sampled after the run
    insitu.h5       (output.fields = insitu | both) the fields' raw sums, binned in the run
    checkpoints/    restart files and state.json (the engine's state at the last one)
    summary.json    sections ``simulation`` (from the ledger), ``analysis`` (from the
                    dumps) and the provenance keys, each writer merging in its own
    fields.h5       the coarse-grained fields
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granjet.errors import InputFileError
from granjet.files import read_json, write_json_atomic
from granjet.rundir.record import RunRecord

# -- file names ---------------------------------------------------------------------------

CONFIG_FILE = "config.toml"
RUN_FILE = "run.json"
LEDGER_FILE = "ledger.csv"
TARGET_FILE = "target.csv"
SUMMARY_FILE = "summary.json"
#: the contacts' dissipation sampled densely (granjet.engines.contact_probe)
ENERGY_PROBE_FILE = "energy_probe.json"
FIELDS_FILE = "fields.h5"
DUMPS_DIR = "dumps"
#: the in-situ coarse-graining's raw sums (output.fields = insitu | both; granjet.insitu)
INSITU_FILE = "insitu.h5"
CHECKPOINTS_DIR = "checkpoints"
#: in CHECKPOINTS_DIR: the engine's state at its last checkpoint
STATE_FILE = "state.json"



def tile_file(k: int) -> str:
    """Name, in the run directory, of the data file of the jet's piece k."""
    return f"tile.{int(k)}.data"

# -- the ledger ---------------------------------------------------------------------------

LEDGER_COLUMNS = ("step", "time", "atoms", "mass", "mass_above", "inserted_mass",
                  "in_target", "wall_overlap", "pair_overlap", "target_force", "feed_force",
                  "wall_seconds", "atom_steps")
"""One row per chunk. ``target_force``: the y force the target exerts on the grains,
``feed_force``: the y force holding the feed rigid takes (what ``fix setforce`` removes
above the flux line), both averaged over the chunk's steps (LAMMPS samples every
``granjet.config.derived.sample_every``), in grain mass x U0^2 / d (positive upward)."""

# -- summary.json -------------------------------------------------------------------------

#: the section the simulation's numbers go in (from the ledger, :mod:`granjet.rundir.summary`)
SIMULATION = "simulation"
#: the section the analysis's numbers go in (:func:`granjet.analysis.pipeline.analyze`)
ANALYSIS = "analysis"


def read_run(run_dir: str | Path) -> RunRecord:
    """The run record of ``run_dir``.

    Raises
    ------
    InputFileError
        Naming the directory if it is none or holds no ``run.json``, and ``run.json`` if
        it is broken or lacks a key.
    """
    run_dir = Path(run_dir)
    if run_dir.is_file():
        raise InputFileError(f"run directory {run_dir}: is a file, not a directory")
    if not run_dir.is_dir():
        raise InputFileError(f"run directory {run_dir}: not found")
    path = run_dir / RUN_FILE
    if not path.exists():
        raise InputFileError(f"run directory {run_dir}: not a granjet run directory "
                             "(no run.json)")
    return RunRecord.from_dict(read_json(path, "run file"), path)


def write_run(run_dir: str | Path, record: RunRecord) -> None:
    """Replace ``run.json`` of ``run_dir`` with ``record``, atomically."""
    write_json_atomic(Path(run_dir) / RUN_FILE, record.to_dict())


def read_summary(run_dir: str | Path) -> dict:
    """``summary.json`` of ``run_dir``, or {} if there is none yet."""
    path = Path(run_dir) / SUMMARY_FILE
    return read_json(path, "summary file") if path.exists() else {}


def merge_summary_file(path: str | Path, extra: dict) -> dict:
    """Merge ``extra``'s top-level keys into the summary file ``path`` (atomically),
    keeping what other writers put there; return the merged summary.

    Raises
    ------
    InputFileError
        If an existing file is not a JSON object (it is left as it is).
    """
    path = Path(path)
    summary = read_json(path, "summary file") if path.exists() else {}
    summary.update(extra)
    write_json_atomic(path, summary)
    return summary


def merge_summary(run_dir: str | Path, extra: dict) -> dict:
    """Merge ``extra`` into ``summary.json`` of ``run_dir``; see :func:`merge_summary_file`."""
    return merge_summary_file(Path(run_dir) / SUMMARY_FILE, extra)


def ledger_header() -> str:
    """The ledger's first line, without its newline."""
    return ",".join(LEDGER_COLUMNS)


def ledger_line(row) -> str:
    """One ledger row (values in LEDGER_COLUMNS order) as written, without its newline:
    floats with 10 significant digits, integers as they are."""
    return ",".join(f"{v:.10g}" if isinstance(v, float) else str(v) for v in row)


def target_header(strips: int) -> str:
    """``target.csv``'s first line for ``strips`` target strips, without its newline."""
    return ",".join(["step"] + [f"strip{k}" for k in range(strips)])


def read_ledger(run_dir: str | Path) -> dict[str, np.ndarray]:
    """The engine's per-chunk ledger of ``run_dir`` as columns (LEDGER_COLUMNS).

    Raises
    ------
    InputFileError
        If the file is unreadable, not a granjet ledger, or holds a non-finite number
        (``pair_overlap`` may be NaN: LIGGGHTS fills it only on rows with a dump frame).
    """
    path = Path(run_dir) / LEDGER_FILE
    try:
        data = np.genfromtxt(path, delimiter=",", names=True, ndmin=1)
    except (OSError, ValueError, IndexError) as exc:  # IndexError: a zero-byte file
        reason = " ".join(str(exc).split()) or "empty file"
        raise InputFileError(f"ledger {path}: unreadable ({reason})") from None
    if data.size == 0 or data.dtype.names != LEDGER_COLUMNS:
        raise InputFileError(f"ledger {path}: empty or not a granjet ledger")
    columns = {name: np.atleast_1d(data[name]) for name in data.dtype.names}
    for name, values in columns.items():
        # LIGGGHTS leaves pair_overlap empty (NaN) on rows without a dump frame
        bad = ~np.isfinite(values) if name != "pair_overlap" else np.isinf(values)
        if bad.any():
            row = int(np.argmax(bad)) + 2
            raise InputFileError(f"ledger {path}: line {row}: column {name} is not a finite "
                                 "number (the file is corrupt)")
    return columns
