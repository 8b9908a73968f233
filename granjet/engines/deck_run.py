"""Reading what a ``granjet deck`` directory's engine wrote, into what ``granjet run``
leaves: ``ledger.csv``, ``target.csv``, run.json's status and summary.json's simulation
section (see :mod:`granjet.deck.standalone` for how the deck and its ledger differ from
the driver's).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from granjet import config as config_mod
from granjet import rundir
from granjet.deck.standalone import LEDGER
from granjet.engines.liggghts import (_LEDGER, LiggghtsRun, fill_pair_overlap, finish_dumps,
                                      liggghts_version)
from granjet.errors import InputFileError
from granjet.files import write_text_atomic
from granjet.rundir import RunRecord, provenance
from granjet.rundir.summary import simulation_summary


def read_deck_ledger(path: Path) -> tuple[int, list[dict]]:
    """The rows of ``deck.ledger.csv`` that make up the run, one per chunk, in order.

    Returns ``(atoms at step 0 after the first feed, rows)``; each row has ``step``,
    ``end_atoms``, ``atoms``, ``mass``, ``mass_above``, ``inserted_mass``, ``in_target``,
    ``wall_overlap``, ``target_force``, ``feed_force``, ``wall_seconds`` (cumulative over
    invocations, up to the checkpoint each one resumed from), ``profile`` (list).
    """
    rows: dict[int, dict] = {}
    start_atoms = None
    offset = 0.0
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise InputFileError(f"deck ledger {path}: unreadable ({exc.strerror})") from None
    for number, line in enumerate(lines, start=1):
        if not line.startswith("#") and "# start" in line:
            # a row cut short by a kill, with the resumed invocation's marker appended to it:
            # the row is after the checkpoint the marker names, so it is dropped anyway
            line = line[line.index("# start", 1):]
        if line.startswith("# start"):
            try:
                step, atoms = (int(float(v)) for v in line.split()[2:4])
            except ValueError:
                raise InputFileError(f"deck ledger {path}: line {number}: not '# start STEP "
                                     "ATOMS'") from None
            if step == 0:
                rows.clear()
                start_atoms, offset = atoms, 0.0
            else:  # a resumed invocation: what the stopped one did after step is redone
                for s in [s for s in rows if s > step]:
                    del rows[s]
                if step not in rows:
                    raise InputFileError(f"deck ledger {path}: line {number}: resumed at step "
                                         f"{step}, but no row for that step precedes it")
                offset = rows[step]["wall_seconds"]
            continue
        if not line.strip() or line.startswith("#"):
            continue
        head, sep, tail = line.partition(",[")
        parts = head.split(",")
        try:
            if not sep or not tail.endswith("]") or len(parts) != 11:
                raise ValueError
            v = [float(p) for p in parts]
            profile = [float(p) for p in tail[:-1].split(",")] if tail[:-1] else []
        except ValueError:
            if number == len(lines):
                break  # the last row of a run that was stopped while writing it
            raise InputFileError(f"deck ledger {path}: line {number}: not a ledger row (the "
                                 "file is corrupt)") from None
        if not all(math.isfinite(x) for x in v + profile):
            raise InputFileError(f"deck ledger {path}: line {number}: not finite numbers")
        step = int(v[0])
        rows[step] = dict(step=step, end_atoms=int(v[1]), atoms=int(v[2]), mass=v[3],
                          mass_above=v[4], inserted_mass=v[5], in_target=int(v[6]),
                          wall_overlap=max(0.0, v[7]), target_force=v[8], feed_force=v[9],
                          wall_seconds=offset + v[10], profile=profile)
    if start_atoms is None:
        raise InputFileError(f"deck ledger {path}: no '# start 0' line: the deck's first "
                             "invocation did not get past its first feed")
    return start_atoms, [rows[s] for s in sorted(rows)]


def _log_facts(run_dir: Path) -> tuple[str, int]:
    """The LAMMPS version and the ranks of the deck's runs, from their logs."""
    version, ranks = "LAMMPS (unknown version)", 1
    for log in sorted(Path(run_dir).glob("log*.lammps")):
        try:
            text = log.read_text(errors="replace")
        except OSError:
            continue
        m = re.search(r"^LAMMPS \((.+)\)", text, re.M)
        if m:
            version = f"LAMMPS {m.group(1)}"
        m = re.search(r"(\d+) by (\d+) by (\d+) MPI processor grid", text)
        if m:
            ranks = max(ranks, math.prod(int(g) for g in m.groups()))
    return version, ranks


def import_deck_run(run_dir: str | Path) -> bool:
    """Turn a deck run's own outputs into what ``granjet run`` leaves; True if it did.

    Writes ``ledger.csv`` and ``target.csv`` (the driver's columns, see the module
    docstring for what differs), sets run.json's ``status`` (``complete`` once the ledger
    reaches the last step), and the ``simulation`` part of ``summary.json``. Does nothing
    (returns False) in a directory without ``deck.ledger.csv``.
    """
    run_dir = Path(run_dir)
    path = run_dir / LEDGER
    meta = rundir.read_run(run_dir)
    if (meta.deck or {}).get("engine") == "liggghts":
        return _import_liggghts(run_dir, meta)
    if not path.exists():
        return False
    cfg = config_mod.load(run_dir / rundir.CONFIG_FILE)
    start_atoms, rows = read_deck_ledger(path)
    if not rows:
        raise InputFileError(f"deck ledger {path}: no chunk finished yet")
    strips = len(meta.target_strips) - 1
    bad = [r for r in rows if len(r["profile"]) != strips]
    if bad:
        raise InputFileError(f"deck ledger {path}: step {bad[0]['step']}: "
                             f"{len(bad[0]['profile'])} target strips where run.json has "
                             f"{strips}; choose an analysis.bin_size that divides D_tar/2")
    dt, unit = meta.dt, meta.time_unit
    out = [rundir.ledger_header()]
    table = [rundir.target_header(strips)]
    previous_step, previous_atoms, atom_steps = 0, start_atoms, 0.0
    for r in rows:
        n = r["step"] - previous_step
        atom_steps += 0.5 * (previous_atoms + r["end_atoms"]) * n
        previous_step, previous_atoms = r["step"], r["atoms"]
        row = (r["step"], r["step"] * dt / unit, r["atoms"], r["mass"], r["mass_above"],
               r["inserted_mass"], r["in_target"], r["wall_overlap"], float("nan"),
               r["target_force"], r["feed_force"], r["wall_seconds"], atom_steps)
        out.append(rundir.ledger_line(row))
        table.append(",".join([str(r["step"])] + [f"{v:.10g}" for v in r["profile"]]))
    write_text_atomic(run_dir / rundir.LEDGER_FILE, "\n".join(out) + "\n")
    write_text_atomic(run_dir / rundir.TARGET_FILE, "\n".join(table) + "\n")
    fill_pair_overlap(run_dir)
    _finish(run_dir, meta, cfg, rows[-1]["step"], *_log_facts(run_dir))
    return True


def _finish(run_dir: Path, meta: RunRecord, cfg, last: int, version: str, ranks: int) -> None:
    """run.json's status and ranks, and summary.json's simulation part, of a deck run."""
    meta.status = "complete" if last >= meta.end_step else f"stopped at step {last}"
    meta.ranks = ranks
    rundir.write_run(run_dir, meta)
    sim = simulation_summary(run_dir)
    sim.update(ranks=ranks, runner="deck")
    rundir.merge_summary(run_dir, {rundir.SIMULATION: sim, **provenance.record(cfg, version)})


_LOOP = re.compile(r"^Loop time of (\S+)")


def _import_liggghts(run_dir: Path, meta: RunRecord) -> bool:
    """The LIGGGHTS deck's ``GRANJET ledger`` lines (in every ``log*.liggghts``, later
    invocations replacing what an earlier one did after the step they resumed from) into
    ledger.csv, as :class:`granjet.engines.liggghts.LiggghtsRun` writes it; wall seconds
    from LIGGGHTS's ``Loop time`` lines; dump headers made LAMMPS's."""
    logs = sorted(run_dir.glob("log*.liggghts"), key=lambda p: p.stat().st_mtime)
    if not logs:
        return False
    lig = LiggghtsRun(run_dir, progress=False)
    rows: dict[int, tuple] = {}
    for log in logs:
        loop, offset, first = 0.0, None, True
        for line in log.read_text(errors="replace").splitlines():
            m = _LOOP.match(line)
            if m:
                loop += float(m.group(1))
                continue
            m = _LEDGER.match(line)
            if not m:
                continue
            step, atoms = int(float(m.group(1))), int(float(m.group(2)))
            mass, above, nin, wall, stray, f_target, f_feed = (float(m.group(i))
                                                                for i in range(3, 10))
            if first:  # this invocation started at the chunk before its first row
                start = step - meta.steps["log_every"]
                for s in [s for s in rows if s > start]:
                    del rows[s]
                offset = rows[start][1] if start in rows else 0.0
                first = False
            fed_n, fed_mass, fed_above = lig._fed(step)
            rows[step] = (atoms - int(round(stray)), offset + loop, mass + fed_mass,
                          above + fed_above, lig.sched.inserted_mass(step), int(round(nin)),
                          max(0.0, wall), f_target, f_feed, fed_n)
    if not rows:
        return False
    dt, unit = meta.dt, meta.time_unit
    out = [rundir.ledger_header()]
    previous_step, previous_atoms, atom_steps = 0, None, 0.0
    for step in sorted(rows):
        end_atoms, wall_s, mass, above, inserted, nin, wall, f_t, f_f, fed_n = rows[step]
        start_atoms = previous_atoms if previous_atoms is not None else end_atoms
        atom_steps += 0.5 * (start_atoms + end_atoms) * (step - previous_step)
        previous_step, previous_atoms = step, end_atoms + fed_n
        row = (step, step * dt / unit, end_atoms + fed_n, mass, above, inserted, nin, wall,
               float("nan"), f_t, f_f, wall_s, atom_steps)
        out.append(rundir.ledger_line(row))
    write_text_atomic(run_dir / rundir.LEDGER_FILE, "\n".join(out) + "\n")
    cfg = lig.cfg
    finish_dumps(run_dir, meta.avg_start_step, stick=cfg.target.kind == "stick")
    fill_pair_overlap(run_dir)
    _finish(run_dir, meta, cfg, max(rows), liggghts_version(), 1)
    return True


