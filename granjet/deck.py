"""``granjet deck``: a run directory that needs nothing but the engine.

:func:`write_deck` prepares a run directory exactly as ``granjet run`` does (config.toml,
run.json, the tiles of jet) and writes a LAMMPS deck that carries the whole run in
LAMMPS's own loop commands: the feed (``read_data ... add append shift``, at the steps the
driver's rule :meth:`granjet.decks.Feed.due` gives), stray removal, the rigid column,
checkpoints and dumps. ``lmp -in in.jet.lmp`` or ``mpirun -n N lmp -in in.jet.lmp`` runs
it; ``lmp -in in.resume.lmp`` resumes it from its newest checkpoint; ``run.sh`` is a
commented batch script that does whichever applies.

The deck cannot gather atoms as the driver does, so it writes its own ledger,
``deck.ledger.csv`` (one row per chunk, the same quantities as far as LAMMPS can compute
them, and the target's strips). :func:`import_deck_run` (called by ``granjet analyze``)
turns it into the driver's ``ledger.csv`` and ``target.csv``: rows of a stopped
invocation after the checkpoint a resumed one started from are dropped, wall-clock time
is made cumulative, the work (atom-steps) is summed as the driver sums it, and the
largest grain-grain overlap, which no cheap LAMMPS command gives, is taken from the dump
frames (NaN on rows without a frame, as for LIGGGHTS runs).

Run by the same LAMMPS on the same number of ranks, the deck issues the driver's command
sequence (same set-up deck, same ``run N pre yes post no`` chunks, same feed commands with
the same numbers, same stray removal and checkpoints), so its dumps are the driver's, byte
for byte, also after a stop and a resume by hand (``tests/test_deck.py``). What the deck
adds (a ``fix ave/time`` sampling reduce computes at the chunk ends, ``print``, group
functions, ``shell mv``) reads the state and changes none of it.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from . import config as config_mod
from . import decks, rundir
from .errors import ConfigError, InputFileError
from .files import write_text_atomic

#: the files of a deck run directory
DECK = "in.jet.lmp"
RESUME = "in.resume.lmp"
LEDGER = "deck.ledger.csv"
SCRIPT = "run.sh"


# -- the schedule ----------------------------------------------------------------------

def feed_schedule(cfg: config_mod.Config, meta: dict) -> list[dict]:
    """Every tile of jet a run adds, in order, as the driver adds them.

    The driver asks :meth:`Feed.due` at step 0 and at the end of every chunk of
    ``log_every`` steps; so does this, with the same arithmetic, so the bottoms are the
    same floats and ``inserted_mass`` the same running sum as the driver's state.

    Returns
    -------
    list of dict
        ``step`` (added at the end of that step), ``piece`` (index into run.json
        ``tiles``), ``file``, ``bottom`` (d), ``inserted_mass`` (mass inserted up to and
        with this tile).
    """
    feed = decks.feed(cfg, meta["tile_length"])
    tiles = meta["tiles"]
    s = meta["steps"]
    entries: list[dict] = []
    state = {"last": None, "inserted": 0.0}

    def add(step: int) -> None:
        for bottom in feed.due(state["last"], step):
            piece = tiles[len(entries) % len(tiles)]
            state["inserted"] += piece["mass"]
            entries.append(dict(step=step, piece=len(entries) % len(tiles), file=piece["file"],
                                bottom=bottom, inserted_mass=state["inserted"]))
            state["last"] = (bottom, step)

    add(0)
    step = 0
    while step < s["end"]:
        step += min(s["log_every"], s["end"] - step)
        add(step)
    return entries


# -- the decks -------------------------------------------------------------------------

#: dump_modify delay of the resume deck: after the checkpoint's step (its frame is on disk
#: already) and not before the window, as the driver's resume deck (evaluated by LAMMPS
#: once the restart is read, since the deck cannot know which checkpoint it resumes)
_RESUME_DELAY = "$((step+1)*(step+1>{a})+{a}*(step+1<={a}))"


def lammps_standalone(cfg: config_mod.Config, meta: dict, resume: bool = False) -> str:
    """The whole-run LAMMPS deck of a prepared run directory (pure: text only).

    ``resume``: the deck that continues from the newest ``checkpoints/restart.*.bin``.
    """
    variables = decks.lammps_variables(cfg)
    s = meta["steps"]
    if resume:
        variables["dump_after"] = _RESUME_DELAY.format(a=variables["avg_start"])
    # the driver's own feed commands, with LAMMPS variables for the tile and its place
    feed = [line.strip() for line in decks.lammps_feed("${feedfile}", "${feedbottom}").splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    return decks.render(
        "lammps/deck.lmp.j2", standalone=True,
        restart="checkpoints/restart.*.bin" if resume else None,
        schedule=feed_schedule(cfg, meta), feed_commands=feed, end=s["end"],
        checkpoint_every=s["checkpoint_every"],
        chunk_command=decks.chunk_command(cfg, s["log_every"]),
        renew_groups=decks.RENEW_GROUPS, deck_name=DECK, resume_name=RESUME, **variables)


def batch_script(run_dir: Path, cfg: config_mod.Config, meta: dict) -> str:
    """A commented batch script (SLURM) that runs the deck, or resumes it."""
    end, dt, unit = meta["steps"]["end"], meta["dt"], meta["time_unit"]
    lines = [
        "#!/bin/bash",
        f"# granjet: run the jet of this directory ({cfg.target.kind} target, D_jet = "
        f"{cfg.jet.width:g} d, {end} steps = {end * dt / unit:g} D_tar/U0) with a plain LAMMPS.",
        "# Needs LAMMPS with the GRANULAR package (tested: 22 Jul 2025); nothing of granjet.",
        "# Submit it from this directory (sbatch run.sh); submit it again after a stop or a",
        "# time limit: it resumes from the newest checkpoint (checkpoints/restart.<step>.bin,",
        f"# written every {meta['steps']['checkpoint_every']} steps). Adapt the #SBATCH lines to "
        "your cluster.",
        "#SBATCH --job-name=granjet",
        "#SBATCH --ntasks=4",
        "#SBATCH --time=24:00:00",
        "set -euo pipefail",
        'cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")}"',
        'LMP="${LMP:-lmp}"                       # your LAMMPS binary',
        'RANKS="${SLURM_NTASKS:-1}"',
        'MPIRUN="${MPIRUN-mpirun -n $RANKS}"     # or srun; MPIRUN= for a serial run',
        "# an even number of ranks cuts the box at the jet's axis first (see in.jet.lmp)",
        'XRANKS=$(( RANKS % 2 == 0 ? 2 : 1 ))',
        "if ls checkpoints/restart.*.bin >/dev/null 2>&1; then",
        "    # resume from the newest checkpoint; its own log, so log.lammps is kept",
        f'    $MPIRUN "$LMP" -var xranks $XRANKS -in {RESUME} -log "log.resume.$(date +%s).lammps"',
        "else",
        f'    $MPIRUN "$LMP" -var xranks $XRANKS -in {DECK}',
        "fi",
        "# Afterwards, wherever granjet is installed (copy this directory there if need be):",
        "#     granjet analyze .     # fields, Euler comparison, summary.json, figures/",
        "# A checkpoint is written as checkpoints/restart.partial and renamed once whole, so a",
        "# stop or a full disk while writing it leaves the previous one to resume from.",
    ]
    return "\n".join(lines) + "\n"


def write_deck(config=None, out: str | Path | None = None, engine: str | None = None,
               overwrite: bool = False) -> Path:
    """Write a run directory that needs nothing but the engine; run nothing.

    Parameters
    ----------
    config : path, Config or None
        The config (None: the built-in default).
    out : path
        The run directory (default ``runs/<config name>``).
    engine : {"lammps", "liggghts"}, optional
        Overrides ``run.engine``.

    Returns
    -------
    Path
        The run directory: ``config.toml``, ``run.json`` (as ``granjet run`` writes it,
        with a ``deck`` entry), ``tile.<k>.data``, the deck(s), ``run.sh``, ``dumps/``,
        ``checkpoints/``.
    """
    from .run import prepare

    if isinstance(config, config_mod.Config):
        cfg, name = config, "run"
    else:
        cfg = config_mod.load(config)
        name = Path(config).stem if config else "default"
    if engine is not None:
        cfg = cfg.replace(**{"run.engine": engine})
    if cfg.output.fields != "dumps":
        raise ConfigError(
            f"output.fields = {cfg.output.fields!r}: must be 'dumps' for `granjet deck` (a "
            "deck for a plain lmp has no granjet driver to bin the grains during the run); "
            "use output.fields = 'dumps' here, or `granjet run` for in-situ fields")
    run_dir = Path(out) if out else Path("runs") / name
    if (run_dir / rundir.RUN_FILE).exists() and not overwrite:
        raise InputFileError(f"--out {run_dir}: already holds a run; resume a deck run with "
                             f"`lmp -in {RESUME}` there, or pass --overwrite, or pick another "
                             "--out")
    prepare(cfg, run_dir, overwrite=overwrite)
    meta = rundir.read_run(run_dir)
    (run_dir / rundir.DUMPS_DIR).mkdir(exist_ok=True)
    (run_dir / rundir.CHECKPOINTS_DIR).mkdir(exist_ok=True)
    if cfg.run.engine == "liggghts":
        files = _write_liggghts(run_dir, cfg, meta)
    else:
        (run_dir / DECK).write_text(lammps_standalone(cfg, meta))
        (run_dir / RESUME).write_text(lammps_standalone(cfg, meta, resume=True))
        files = [DECK, RESUME]
        if cfg.target.kind == "stick":
            (run_dir / "stick.lmp").write_text(decks.lammps_stick())
            files.append("stick.lmp")
        script = run_dir / SCRIPT
        script.write_text(batch_script(run_dir, cfg, meta))
        script.chmod(0o755)
        files.append(SCRIPT)
    meta["deck"] = dict(engine=cfg.run.engine, files=files, ledger=LEDGER,
                        run=f"lmp -in {DECK}" if cfg.run.engine == "lammps"
                        else "liggghts -in in.jet.liggghts")
    rundir.write_run(run_dir, meta)
    return run_dir


def _write_liggghts(run_dir: Path, cfg: config_mod.Config, meta: dict) -> list[str]:
    """The LIGGGHTS deck (its loop already lives in the deck) and one resume deck per
    checkpoint step (LIGGGHTS's deck is rendered for the step it starts from)."""
    from .engines import liggghts

    (run_dir / DECK).unlink(missing_ok=True)  # prepare's LAMMPS set-up deck: not this run's
    deck = liggghts.write_inputs(run_dir, cfg, meta)
    files = [deck.name, "plate.stl", "feed.dump"]
    resume = run_dir / "resume"
    resume.mkdir(exist_ok=True)
    for step in liggghts.schedule(cfg, meta).checkpoints:
        if step < meta["steps"]["end"]:
            (resume / f"in.resume.{step}.liggghts").write_text(liggghts.liggghts_deck(
                cfg, meta, start=step, restart=f"checkpoints/restart.{step}.bin"))
    files.append("resume/")
    if cfg.target.kind == "stick":
        files.append("stick.liggghts")
    script = run_dir / SCRIPT
    script.write_text("\n".join([
        "#!/bin/bash",
        "# granjet: run the jet of this directory with LIGGGHTS (serial: LIGGGHTS 3.8 crashes",
        "# under MPI when the feed adds grains to a mesh target). Resume by hand from the",
        "# newest checkpoint checkpoints/restart.<S>.bin with its deck",
        "# resume/in.resume.<S>.liggghts and a log of its own (the analysis reads every",
        "# log*.liggghts):",
        "#     liggghts -in resume/in.resume.<S>.liggghts -log log.resume.<S>.liggghts",
        "set -euo pipefail",
        'cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")}"',
        "liggghts -in in.jet.liggghts -log log.liggghts",
        "# then: granjet analyze .",
    ]) + "\n")
    script.chmod(0o755)
    files.append(SCRIPT)
    return files


# -- reading what the deck wrote -------------------------------------------------------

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
    from .engines.liggghts import fill_pair_overlap

    run_dir = Path(run_dir)
    path = run_dir / LEDGER
    meta = rundir.read_run(run_dir)
    if meta.get("deck", {}).get("engine") == "liggghts":
        return _import_liggghts(run_dir, meta)
    if not path.exists():
        return False
    cfg = config_mod.load(run_dir / rundir.CONFIG_FILE)
    start_atoms, rows = read_deck_ledger(path)
    if not rows:
        raise InputFileError(f"deck ledger {path}: no chunk finished yet")
    strips = len(meta["target_strips"]) - 1
    bad = [r for r in rows if len(r["profile"]) != strips]
    if bad:
        raise InputFileError(f"deck ledger {path}: step {bad[0]['step']}: "
                             f"{len(bad[0]['profile'])} target strips where run.json has "
                             f"{strips}; choose an analysis.bin_size that divides D_tar/2")
    dt, unit = float(meta["dt"]), float(meta["time_unit"])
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


def _finish(run_dir: Path, meta: dict, cfg, last: int, version: str, ranks: int) -> None:
    """run.json's status and ranks, and summary.json's simulation part, of a deck run."""
    from . import provenance
    from .run import simulation_summary

    meta.update(status="complete" if last >= meta["end_step"] else f"stopped at step {last}",
                ranks=ranks)
    rundir.write_run(run_dir, meta)
    sim = simulation_summary(run_dir)
    sim.update(ranks=ranks, runner="deck")
    rundir.merge_summary(run_dir, {rundir.SIMULATION: sim, **provenance.record(cfg, version)})


_LOOP = re.compile(r"^Loop time of (\S+)")


def _import_liggghts(run_dir: Path, meta: dict) -> bool:
    """The LIGGGHTS deck's ``GRANJET ledger`` lines (in every ``log*.liggghts``, later
    invocations replacing what an earlier one did after the step they resumed from) into
    ledger.csv, as :class:`granjet.engines.liggghts.LiggghtsRun` writes it; wall seconds
    from LIGGGHTS's ``Loop time`` lines; dump headers made LAMMPS's."""
    from .engines.liggghts import (_LEDGER, LiggghtsRun, fill_pair_overlap, finish_dumps,
                                   liggghts_version)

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
                start = step - meta["steps"]["log_every"]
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
    dt, unit = float(meta["dt"]), float(meta["time_unit"])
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
    finish_dumps(run_dir, meta["avg_start_step"], stick=cfg.target.kind == "stick")
    fill_pair_overlap(run_dir)
    _finish(run_dir, meta, cfg, max(rows), liggghts_version(), 1)
    return True


def deck_cli(args) -> int:
    """``granjet deck [CONFIG] --out DIR [--engine lammps|liggghts]``: say how to run it."""
    run_dir = write_deck(args.config, out=args.out, engine=args.engine,
                         overwrite=getattr(args, "overwrite", False))
    meta = json.loads((run_dir / rundir.RUN_FILE).read_text())
    deck = meta["deck"]
    print(f"run directory: {run_dir}  (nothing was run)")
    print(f"  files: {', '.join(deck['files'])}, tile.*.data, run.json, config.toml")
    if deck["engine"] == "lammps":
        print(f"  run it there:     lmp -in {DECK}     (or: mpirun -n N lmp -var xranks 2 "
              f"-in {DECK}, for an even N)")
        print(f"  resume it:        lmp -in {RESUME} -log log.resume.lammps   (newest "
              "checkpoint)")
        print(f"  batch script:     {run_dir / SCRIPT}   (runs or resumes; edit #SBATCH)")
    else:
        print("  run it there:     liggghts -in in.jet.liggghts -log log.liggghts")
        print("  resume it:        liggghts -in resume/in.resume.<S>.liggghts -log "
              "log.resume.<S>.liggghts   (S: the newest checkpoints/restart.<S>.bin)")
    print(f"  then analyse it:  granjet analyze {run_dir}")
    return 0
