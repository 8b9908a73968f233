"""``granjet deck``: a run directory that needs nothing but the engine.

:func:`write_deck` prepares a run directory exactly as ``granjet run`` does (config.toml,
run.json, the tiles of jet) and writes a LAMMPS deck that carries the whole run in
LAMMPS's own loop commands: the feed (``read_data ... add append shift``, at the steps the
driver's rule :meth:`granjet.deck.render.Feed.due` gives), stray removal, the rigid column,
checkpoints and dumps. ``lmp -in in.jet.lmp`` or ``mpirun -n N lmp -in in.jet.lmp`` runs
it; ``lmp -in in.resume.lmp`` resumes it from its newest checkpoint; ``run.sh`` is a
commented batch script that does whichever applies.

The deck cannot gather atoms as the driver does, so it writes its own ledger,
``deck.ledger.csv`` (one row per chunk, the same quantities as far as LAMMPS can compute
them, and the target's strips). :func:`granjet.engines.deck_run.import_deck_run` (called
by ``granjet analyze``) turns it into the driver's ``ledger.csv`` and ``target.csv``:
rows of a stopped invocation after the checkpoint a resumed one started from are dropped,
wall-clock time is made cumulative, the work (atom-steps) is summed as the driver sums it, and the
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

from pathlib import Path

from granjet import config as config_mod
from granjet import rundir
from granjet.deck import liggghts
from granjet.deck import render as decks
from granjet.deck.prepare import prepare
from granjet.errors import ConfigError, InputFileError, arg
from granjet.rundir import RunRecord

#: the files of a deck run directory
DECK = "in.jet.lmp"
RESUME = "in.resume.lmp"
LEDGER = "deck.ledger.csv"
SCRIPT = "run.sh"


# -- the schedule ----------------------------------------------------------------------

def feed_schedule(cfg: config_mod.Config, meta: RunRecord) -> list[dict]:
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
    feed = decks.feed(cfg, meta.tile_length)
    tiles = meta.tiles
    s = meta.steps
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


def lammps_standalone(cfg: config_mod.Config, meta: RunRecord, resume: bool = False) -> str:
    """The whole-run LAMMPS deck of a prepared run directory (pure: text only).

    ``resume``: the deck that continues from the newest ``checkpoints/restart.*.bin``.
    """
    variables = decks.lammps_variables(cfg)
    s = meta.steps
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


def batch_script(cfg: config_mod.Config, meta: RunRecord) -> str:
    """A commented batch script (Slurm) that runs the deck, or resumes it
    (``inputs/slurm/deck.sh.j2``)."""
    end = meta.steps["end"]
    return decks.render("slurm/deck.sh.j2", kind=cfg.target.kind,
                        jet_width=f"{cfg.jet.width:g}", end=end,
                        duration=f"{end * meta.dt / meta.time_unit:g}",
                        checkpoint_every=meta.steps["checkpoint_every"], deck_name=DECK,
                        resume_name=RESUME)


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
    if isinstance(config, config_mod.Config):
        cfg, name = config, "run"
    else:
        cfg = config_mod.load(config)
        name = Path(config).stem if config else "default"
    if engine is not None:
        cfg = cfg.replace(**{"run.engine": engine})
    if cfg.axisymmetric:
        raise ConfigError(
            "jet.geometry = 'axisymmetric': `granjet deck` writes planar decks only (the "
            "round jet's whole-run deck is not written yet); use `granjet run` for a round "
            "jet, or jet.geometry = 'planar'")
    if cfg.output.fields != "dumps":
        raise ConfigError(
            f"output.fields = {cfg.output.fields!r}: must be 'dumps' for `granjet deck` (a "
            "deck for a plain lmp has no granjet driver to bin the grains during the run); "
            "use output.fields = 'dumps' here, or `granjet run` for in-situ fields")
    run_dir = Path(out) if out else Path("runs") / name
    if (run_dir / rundir.RUN_FILE).exists() and not overwrite:
        raise InputFileError(f"{arg('out')} {run_dir}: already holds a run; resume a deck run "
                             f"with `lmp -in {RESUME}` there, or pass {arg('overwrite')}, or "
                             f"pick another {arg('out')}")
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
        _write_script(run_dir, batch_script(cfg, meta))
        files.append(SCRIPT)
    meta.deck = dict(engine=cfg.run.engine, files=files, ledger=LEDGER,
                     run=f"lmp -in {DECK}" if cfg.run.engine == "lammps"
                     else "liggghts -in in.jet.liggghts")
    rundir.write_run(run_dir, meta)
    return run_dir


def _write_script(run_dir: Path, text: str) -> None:
    script = run_dir / SCRIPT
    script.write_text(text)
    script.chmod(0o755)


def _write_liggghts(run_dir: Path, cfg: config_mod.Config, meta: RunRecord) -> list[str]:
    """The LIGGGHTS deck (its loop already lives in the deck) and one resume deck per
    checkpoint step (LIGGGHTS's deck is rendered for the step it starts from)."""
    (run_dir / DECK).unlink(missing_ok=True)  # prepare's LAMMPS set-up deck: not this run's
    deck = liggghts.write_inputs(run_dir, cfg, meta)
    files = [deck.name, "plate.stl", "feed.dump"]
    resume = run_dir / "resume"
    resume.mkdir(exist_ok=True)
    for step in liggghts.schedule(cfg, meta).checkpoints:
        if step < meta.steps["end"]:
            (resume / f"in.resume.{step}.liggghts").write_text(liggghts.liggghts_deck(
                cfg, meta, start=step, restart=f"checkpoints/restart.{step}.bin"))
    files.append("resume/")
    if cfg.target.kind == "stick":
        files.append("stick.liggghts")
    _write_script(run_dir, decks.render("slurm/deck_liggghts.sh.j2"))
    files.append(SCRIPT)
    return files
