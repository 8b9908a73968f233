"""The run record: what ``prepare`` derived from the config, typed, in ``run.json``.

:func:`granjet.deck.prepare.prepare` computes every derived quantity of a run once (time
step, step counts and cadences, box, flux line, the packing's pieces, the target's strips,
the contact law) and writes them here; the engines, the analysis, sweeps and the API read
the record back whole (:func:`granjet.rundir.read_run`) instead of recomputing any of them.
The keys on disk are the field names, in this order; ``ranks`` (set when the engine
starts) and ``deck`` (a ``granjet deck`` directory) are written only when set.

Schema versions: 1 is this set of keys. A ``run.json`` without ``schema`` was written
before the record had one, with the same keys, and reads as version 1.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from granjet.errors import InputFileError

#: the version of the record's keys that this granjet writes and reads
SCHEMA = 1

#: the numbers of a run's step counts and cadences (``steps``): its end, the start of the
#: averaging window, the steps between dump frames, ledger rows (a chunk), checkpoints and
#: force samples
STEP_KEYS = ("end", "avg_start", "dump_every", "log_every", "checkpoint_every",
             "sample_every")


@dataclass
class RunRecord:
    """``run.json``: lengths in d, times in d/U0 unless a field says otherwise.

    ``status`` is ``prepared``, ``running``, ``complete`` or (a ``granjet deck`` run
    imported before its end) ``stopped at step N``.
    """

    engine: str
    status: str
    dt: float
    #: D_tar/U0 in d/U0: the unit of the configured durations
    time_unit: float
    steps: dict
    avg_start_step: int
    end_step: int
    dump_every: int
    grain_density: float
    u0: float
    #: the packing's statistics (granjet.packing.Packing.stats)
    packing: dict
    packing_fraction: float
    #: mass per area of the jet: grain density x packing fraction
    jet_density: float
    jet_width: float
    target_width: float
    target_thickness: float
    #: (xlo, xhi, ylo, yhi) of the simulation box
    box: list
    #: the rigid feed's lower edge (granjet.config.derived.flux_line)
    flux_line: float
    #: what the rigid feed should not disturb: Euler's pressure there over p_max
    euler_pressure_at_flux_line: float
    #: the pieces of the jet's packing in the order they are fed: file, n, mass
    tiles: list
    tile_length: float
    repeat_length: float
    #: edges (d) of the strips of target.csv, the target's pressure profile
    target_strips: list
    contact: dict
    provenance: dict
    ranks: int | None = None
    deck: dict | None = None
    schema: int = SCHEMA

    def to_dict(self) -> dict:
        """The record as written to ``run.json`` (fields not set are left out)."""
        out = dataclasses.asdict(self)
        for key in ("ranks", "deck"):
            if out[key] is None:
                del out[key]
        return out

    @classmethod
    def from_dict(cls, data: dict, path: str | Path = "run.json") -> "RunRecord":
        """A record from ``run.json``'s contents.

        Raises
        ------
        InputFileError
            If a key is missing, unknown, of the wrong type, or the schema is newer.
        """
        if not isinstance(data, dict):
            raise InputFileError(f"run file {path}: not a JSON object")
        schema = data.get("schema", 1)
        if schema != SCHEMA:
            raise InputFileError(f"run file {path}: schema {schema!r}; this granjet reads "
                                 f"schema {SCHEMA} (made by another granjet version)")
        fields = dataclasses.fields(cls)
        required = [f.name for f in fields if f.default is dataclasses.MISSING]
        missing = [k for k in required if k not in data]
        if missing:
            raise InputFileError(f"run file {path}: missing key(s) {', '.join(missing)}")
        unknown = sorted(set(data) - {f.name for f in fields})
        if unknown:
            raise InputFileError(f"run file {path}: unknown key(s) {', '.join(unknown)}")
        values = {}
        for f in fields:
            if f.name not in data:
                continue
            values[f.name] = _typed(f, data[f.name], path)
        return cls(**values)


_NUMBER = (int, float)


def _typed(f: dataclasses.Field, value, path):
    """``value`` as field ``f``'s type, or an InputFileError naming the key."""
    kind = f.type.split(" |")[0]  # the annotation as text (from __future__ annotations)
    want = {"str": str, "float": _NUMBER, "int": int, "dict": dict, "list": list}[kind]
    if value is None and "None" in f.type:
        return None
    if isinstance(value, bool) or not isinstance(value, want):
        raise InputFileError(f"run file {path}: {f.name} = {value!r}: must be a {kind}")
    return float(value) if kind == "float" else value


__all__ = ["RunRecord", "SCHEMA", "STEP_KEYS"]
