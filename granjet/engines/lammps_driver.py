"""Drive a prepared run directory through the ``lammps`` Python module.

The same code runs serially in the ``granjet`` process and under MPI, one copy per rank:
either ``mpiexec -n N python -m granjet.engines.lammps_driver RUN_DIR``, which
``granjet run --np N`` starts, or in each of the N ``granjet run`` processes a site's
launcher started (``srun granjet run``, see :mod:`granjet.runtime.mpi`). Every rank issues the
same LAMMPS commands; every decision (when to add a tile of jet, when to checkpoint)
follows from the step count alone, so the ranks never disagree. Only rank 0 writes
granjet's own files (ledger, state, progress).

The run directory is prepared by :func:`granjet.deck.prepare.prepare`: ``config.toml``,
``run.json`` (steps, cadences, tile mass), ``tile.data`` (the packing) and ``in.jet.lmp``
(the set-up deck). The driver adds ``log.lammps``, ``ledger.csv`` (one row per chunk),
``dumps/``, ``checkpoints/`` with ``state.json``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from granjet import config as config_mod
from granjet.config import derived
from granjet.deck import render as decks
from granjet.engines.checkpoint import full_disk_error, load_state, truncate_after
from granjet.errors import EngineError, GranjetError, InputFileError, Stopped
from granjet.fields import insitu
from granjet.fields.ejecta import ejecta_margin
from granjet.files import atomic_file, write_json_atomic
from granjet.progress import bar
from granjet.rundir import (CHECKPOINTS_DIR, CONFIG_FILE, DUMPS_DIR, INSITU_FILE, LEDGER_FILE,
                            STATE_FILE, TARGET_FILE, ledger_header, ledger_line, read_run,
                            target_header)
from granjet.rundir import provenance
from granjet.runtime.lammps import lammps_module, open_lammps
from granjet.runtime.mpi import world
from scipy.spatial import cKDTree

# signals that stop a run cleanly: Ctrl-C, and SIGTERM, which schedulers send before a kill
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# ranks along x for an even number of ranks: the box is cut at the jet's symmetry axis
X_RANKS = 2

def max_pair_overlap(x: np.ndarray, y: np.ndarray, radius: np.ndarray,
                     z: np.ndarray | None = None) -> float:
    """Largest overlap r_i + r_j - |x_i - x_j| over all touching pairs, 0 if none (in 3D
    with ``z``)."""
    if len(x) < 2:
        return 0.0
    pts = np.column_stack([x, y] if z is None else [x, y, z])
    pairs = cKDTree(pts).query_pairs(r=2.0 * float(radius.max()), output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    if z is None:
        gap = np.hypot(*(pts[i] - pts[j]).T) - radius[i] - radius[j]
    else:
        gap = np.linalg.norm(pts[i] - pts[j], axis=1) - radius[i] - radius[j]
    return max(0.0, float(-gap.min()))


def ledger_numbers(x, y, radius, mass, flux_line, target_half, target_thickness,
                   z=None) -> dict:
    """What a ledger row says about the grains, from their gathered arrays.

    Computed in numpy rather than by LAMMPS computes: a compute asked twice at the same
    step returns its cached value, which would miss grains deleted since (strays). With
    ``z`` (a round jet on a disk) "over the target" is within its radius of the y axis.
    """
    over_target = (np.abs(x) if z is None else np.hypot(x, z)) < target_half
    return dict(
        mass=float(mass.sum()),
        mass_above=float(mass[y > flux_line].sum()),
        in_target=int(np.count_nonzero(over_target & (y < 0.0) & (y > -target_thickness))),
        wall_overlap=float(max(0.0, np.max(radius - y, where=over_target & (y > 0.0),
                                           initial=0.0))),
        pair_overlap=max_pair_overlap(x, y, radius, z),
    )


class LammpsDriver:
    """Runs the jet of one run directory from its start or its last checkpoint."""

    def __init__(self, run_dir: str | Path, resume: bool = False, progress: bool = True):
        self.run_dir = Path(run_dir).resolve()
        self.cfg = config_mod.load(self.run_dir / CONFIG_FILE)
        self.meta = read_run(self.run_dir)
        self.feed = decks.feed(self.cfg, self.meta.tile_length)
        self.resume = resume
        self.show_progress = progress
        self.lmp = None
        self.rank = 0
        self.balance: tuple[str, ...] = ()
        self._stop = 0  # set by SIGINT/SIGTERM: checkpoint and stop after the current chunk
        self._saved: dict | None = None  # the state of the last checkpoint written
        self.insitu: insitu.InSituSums | None = None  # output.fields = insitu | both

    # -- LAMMPS calls -----------------------------------------------------------------
    def command(self, cmd: str, stage: str = "run") -> None:
        try:
            self.lmp.command(cmd)
        except Exception as exc:  # the lammps module raises a bare Exception
            raise EngineError(stage, cmd, str(exc), run_dir=self.run_dir) from None

    def commands(self, text: str, stage: str) -> None:
        for line in text.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                self.command(line, stage)

    def scalar(self, compute_id: str) -> float:
        return float(self.lmp.extract_compute(compute_id, 0, 0))

    # -- set-up -----------------------------------------------------------------------
    def _open(self, state: dict | None) -> None:
        self.lmp = open_lammps(("-log", "none", "-screen", "none", "-nocite"), world=True)
        self.rank = int(self.lmp.extract_setting("world_rank"))
        ranks, launched = int(self.lmp.extract_setting("world_size")), world().size
        if ranks != launched:  # e.g. a LAMMPS built without MPI, under a launcher
            raise EngineError("setup", "open LAMMPS", f"LAMMPS sees {ranks} rank(s) where MPI "
                              f"has {launched} processes: this LAMMPS is not built on the MPI "
                              "that started them (docs/cluster.md)",
                              run_dir=self.run_dir)
        method = decks.decomposition(ranks, os.environ.get(decks.DECOMPOSITION_VARIABLE))
        self.balance = decks.mpi_chunk(method)  # before every chunk
        log = self.run_dir / "log.lammps"
        self.command(f"log {log}{' append' if state else ''}", "setup")
        if ranks % 2 == 0:
            self.command(f"variable xranks index {X_RANKS}", "setup")  # see jet.lmp.j2
        if state:
            deck = decks.lammps_deck(self.cfg, restart=f"{CHECKPOINTS_DIR}/{state['restart']}",
                                     restart_step=state["step"])
        else:
            deck = (self.run_dir / "in.jet.lmp").read_text()
        try:
            self.commands(deck, "setup")
        except EngineError as exc:
            if exc.command.startswith("read_restart"):
                raise InputFileError(
                    f"checkpoint {self.run_dir / CHECKPOINTS_DIR / state['restart']}: LAMMPS "
                    f"cannot read it ({exc.engine_message.strip()}); the run cannot resume "
                    "from it: start it over with --overwrite") from None
            raise
        self.commands("\n".join(decks.mpi_setup(self.cfg, method)), "setup")

    def _load_state(self) -> dict | None:
        if not self.resume:
            return None
        self._saved = load_state(self.run_dir, "lammps")
        return dict(self._saved)

    # -- the feed ---------------------------------------------------------------------
    def _add_tiles(self, step: int, state: dict) -> None:
        """Put the next pieces of jet on top while they fit (pieces in turn, see Feed)."""
        last = (state["tile_bottom"], state["tile_step"]) if state["tiles"] else None
        bottoms = self.feed.due(last, step)
        tiles = self.meta.tiles
        for bottom in bottoms:
            piece = tiles[state["tiles"] % len(tiles)]
            self.commands(decks.lammps_feed(piece["file"], bottom, self.cfg.axisymmetric),
                          "feed")
            state["tiles"] += 1
            state["tile_bottom"], state["tile_step"] = bottom, step
            state["inserted_mass"] += piece["mass"]

    # -- the loop ---------------------------------------------------------------------
    def run(self) -> dict:
        # LAMMPS opens the deck's dump and data paths relative to the working directory
        cwd = os.getcwd()
        os.chdir(self.run_dir)
        try:
            return self._run()
        finally:
            os.chdir(cwd)

    def _run(self) -> dict:
        state = self._load_state()
        self._open(state)
        s = self.meta.steps
        ckdir = self.run_dir / CHECKPOINTS_DIR
        if self.rank == 0:
            ckdir.mkdir(exist_ok=True)
            if self.cfg.output.fields in insitu.WITH_DUMPS:  # an in-situ-only run has none
                (self.run_dir / DUMPS_DIR).mkdir(exist_ok=True)
        if state is None:
            state = dict(engine="lammps", step=0, tiles=0, tile_bottom=0.0, tile_step=0,
                         inserted_mass=0.0, wall_seconds=0.0, atom_steps=0.0, restart=None)
            if self.rank == 0:
                truncate_after(self.run_dir, -1)  # left by a run killed before its 1st checkpoint
                (self.run_dir / LEDGER_FILE).write_text(ledger_header() + "\n")
                strips = len(self.meta.target_strips) - 1
                (self.run_dir / TARGET_FILE).write_text(target_header(strips) + "\n")
            self._add_tiles(0, state)
        elif self.rank == 0:
            truncate_after(self.run_dir, state["step"])
        self._insitu_start(state)
        if self.cfg.target.kind == "stick" and self.rank == 0:
            (self.run_dir / "stick.lmp").write_text(decks.lammps_stick())
        bar = self._progress(state["step"], s["end"])
        step = state["step"]
        previous = ({s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
                    if self._main_thread() else {})
        try:
            while step < s["end"]:
                n = min(s["log_every"], s["end"] - step)
                # Every chunk starts with a full set-up (decks.chunk_command). It costs one
                # force evaluation per chunk, and it makes a serial run resumed from any
                # checkpoint bitwise identical to one never stopped.
                cmd = decks.chunk_command(self.cfg, n)
                for renew in decks.RENEW_GROUPS + self.balance:
                    self.command(renew)
                natoms = self.lmp.get_natoms()
                t0 = time.perf_counter()
                self.command(cmd)
                dt_wall = time.perf_counter() - t0
                self._check_speed_bound(step, cmd)
                step += n
                state["step"] = step
                state["wall_seconds"] += dt_wall
                state["atom_steps"] += 0.5 * (natoms + self.lmp.get_natoms()) * n
                if self.insitu is not None:  # before the feed: the frame a dump would hold
                    state["wall_seconds"] += self._insitu_frame(step)
                self._add_tiles(step, state)
                if self.scalar("nstray") > 0:
                    self.command("delete_atoms variable stray compress no", "feed")
                self._log(step, state)
                if int(self.lmp.extract_setting("world_size")) > 1:
                    # on every chunk, so that a checkpoint off the cadence (a stop) adds
                    # nothing to the run: decks.RESTART_SETUP
                    self.command(decks.RESTART_SETUP, "checkpoint")
                if bar is not None:
                    bar.update(n)
                    bar.set_postfix_str(
                        f"t={step * self.meta.dt / self.meta.time_unit:.2f} D_tar/U0, "
                        f"{natoms} grains, "
                        f"{natoms * n / max(dt_wall, 1e-9) / 1e6:.1f} M atom-steps/s")
                stop = self._agreed_stop()
                if step % s["checkpoint_every"] == 0 or step == s["end"] or stop:
                    self._checkpoint(state)
                if stop:
                    raise Stopped(stop, told=self.rank == 0)
        except (GranjetError, OSError) as exc:
            full = full_disk_error(self.run_dir, exc, self._saved)
            if full is None:
                raise
            raise full from None
        except Stopped as stop:
            if bar is not None:
                bar.close()
                bar = None
            if self.rank == 0:
                print(f"\ngranjet: stopped by {stop} at step {step}, checkpoint written; resume "
                      f"with: granjet run --resume {self.run_dir}", file=sys.stderr)
            raise
        finally:
            if bar is not None:
                bar.close()
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        self.lmp.close()
        return state

    def _check_speed_bound(self, step: int, cmd: str) -> None:
        """Stop if a grain not in ``near`` came within reach of the target in this chunk.

        Its contacts with the target were not computed (see
        ``granjet.config.derived.near_margin``), so the chunk is wrong; the checkpoints
        before it are not affected.
        """
        intruders = float(self.lmp.extract_fix("forces", 0, 1, 2))  # mean count per sample
        if intruders > 0:
            margin = derived.near_margin(self.meta.dt, self.meta.steps["log_every"],
                                       self.cfg.jet.polydispersity)
            raise EngineError(
                "run", cmd,
                f"in the chunk from step {step}, a grain came within reach of the target "
                f"from farther than {margin:g} d, faster than granjet.config.derived.SPEED_BOUND "
                f"= {derived.SPEED_BOUND:g} U0, so its contacts with the target were not "
                "computed; the run is stopped (its checkpoints before that step are "
                "sound). No grain this fast is expected in a dense jet: please report it "
                "with this run's config", run_dir=self.run_dir)

    @staticmethod
    def _main_thread() -> bool:
        return threading.current_thread() is threading.main_thread()

    def _on_signal(self, signum, frame) -> None:
        # A LAMMPS run cannot be interrupted safely mid-chunk: note the request and stop,
        # with a checkpoint, once the chunk is done.
        self._stop = signum

    def _agreed_stop(self) -> int:
        """The signal any rank was stopped by, or 0 (all ranks must checkpoint together)."""
        if int(self.lmp.extract_setting("world_size")) == 1:
            return self._stop
        from mpi4py import MPI

        return int(MPI.COMM_WORLD.allreduce(self._stop, op=MPI.MAX))

    def _progress(self, start: int, end: int):
        if self.rank != 0 or not self.show_progress:
            return None
        return bar(end, start, f"{self.cfg.target.kind} jet")

    def _log(self, step: int, state: dict) -> None:
        # gather_atoms_concat is collective: every rank calls it, rank 0 uses it
        n = self.lmp.get_natoms()
        x = np.ctypeslib.as_array(self.lmp.gather_atoms_concat("x", 1, 3)).reshape(n, 3)
        r = np.ctypeslib.as_array(self.lmp.gather_atoms_concat("radius", 1, 1))
        m = np.ctypeslib.as_array(self.lmp.gather_atoms_concat("rmass", 1, 1))
        # chunk means of fix ave/time (the same on every rank: global values)
        forces = [float(self.lmp.extract_fix("forces", 0, 1, i)) for i in range(2)]
        profile = list(self.lmp.extract_variable("profile", None, 2))  # LMP_VAR_VECTOR
        strips = len(self.meta.target_strips) - 1
        if len(profile) != strips:
            raise EngineError("run", "variable profile vector f_strips[3]",
                              f"LAMMPS made {len(profile)} strips over the target where "
                              f"granjet expects {strips} (target.strip_edges); choose an "
                              "analysis.bin_size that divides D_tar/2", run_dir=self.run_dir)
        if self.rank != 0:
            return
        g = ledger_numbers(x[:, 0], x[:, 1], r, m, self.meta.flux_line,
                           0.5 * self.meta.target_width, self.meta.target_thickness,
                           z=x[:, 2] if self.cfg.axisymmetric else None)
        row = (step, step * self.meta.dt / self.meta.time_unit, n, g["mass"],
               g["mass_above"], state["inserted_mass"], g["in_target"], g["wall_overlap"],
               g["pair_overlap"], forces[0], forces[1], state["wall_seconds"],
               state["atom_steps"])
        with open(self.run_dir / LEDGER_FILE, "a") as fh:
            fh.write(ledger_line(row) + "\n")
        with open(self.run_dir / TARGET_FILE, "a") as fh:
            fh.write(",".join([str(step)] + [f"{v:.10g}" for v in profile]) + "\n")

    def _checkpoint(self, state: dict) -> None:
        step = state["step"]
        name = f"restart.{step}.bin"
        try:
            self.command(f"write_restart {CHECKPOINTS_DIR}/{name}", "checkpoint")
        except EngineError:
            if self.rank == 0:  # a half-written restart is no checkpoint
                (self.run_dir / CHECKPOINTS_DIR / name).unlink(missing_ok=True)
            raise
        old = state.get("restart")
        try:
            old_sums = self._insitu_save(state)
        except GranjetError:  # no sums, no checkpoint: the restart goes too
            if self.rank == 0:
                (self.run_dir / CHECKPOINTS_DIR / name).unlink(missing_ok=True)
            raise
        state["restart"], state["checkpoint_step"] = name, step
        if self.rank == 0:
            # the new restart is named in state.json before the old one goes
            try:
                write_json_atomic(self.run_dir / CHECKPOINTS_DIR / STATE_FILE, state)
            except GranjetError:  # state.json still names the old restart: keep only it
                (self.run_dir / CHECKPOINTS_DIR / name).unlink(missing_ok=True)
                if state.get("insitu") not in (None, old_sums):  # and its in-situ sums
                    (self.run_dir / CHECKPOINTS_DIR / state["insitu"]).unlink(missing_ok=True)
                raise
            if old and old != name:
                (self.run_dir / CHECKPOINTS_DIR / old).unlink(missing_ok=True)
            self._insitu_saved(old_sums, state.get("insitu"))
        self._saved = dict(state)

    # -- in-situ coarse-graining (output.fields = insitu | both; granjet.insitu) ---------
    def _insitu_start(self, state: dict) -> None:
        """The in-situ sums: new, or on a resume those of the frames before the checkpoint
        (None when the run keeps dumps only)."""
        if self.cfg.output.fields not in insitu.WITH_INSITU:
            return
        win = insitu.window(self.meta, self.cfg)
        if state.get("insitu"):
            path = self.run_dir / CHECKPOINTS_DIR / state["insitu"]
            self.insitu = insitu.InSituSums.load(path)
            if self.insitu.step != state["step"] or self.insitu.window != win:
                raise InputFileError(f"in-situ sums {path}: written at step "
                                     f"{self.insitu.step} for {self.insitu.window}, not for "
                                     f"this checkpoint (step {state['step']}, {win}); start "
                                     "the run over with --overwrite")
            return
        if 0 < state["step"] and win.first_step <= state["step"]:
            raise InputFileError(f"checkpoint state {self.run_dir / CHECKPOINTS_DIR / STATE_FILE}"
                                 f": names no in-situ sums of the frames up to step "
                                 f"{state['step']}; start the run over with --overwrite")
        self.insitu = insitu.InSituSums(insitu.grid(self.meta, self.cfg), win,
                                        ejecta_margin(self.meta.jet_width),
                                        insitu.control(self.meta))
        if state["step"] == 0 and win.first_step == 0:  # the window opens at step 0
            self.command("run 0 pre yes post no")
            self._insitu_frame(0)

    def _insitu_frame(self, step: int) -> float:
        """Add the frame at ``step``, if the window has one there, to the in-situ sums:
        every rank bins its own grains from LAMMPS's arrays, rank 0 adds the ranks' sums.
        Returns the seconds it took (engine time, as a dump's writing is)."""
        if self.insitu.window.block(step) is None:
            return 0.0
        t0 = time.perf_counter()
        lmp, lib = self.lmp, lammps_module()
        n = int(lmp.extract_global("nlocal"))

        def local(array, cols):  # LAMMPS's own memory, nlocal rows (none if nlocal = 0)
            return np.zeros((0, cols)) if n == 0 else np.asarray(array)[:n].reshape(n, cols)

        ids = local(lmp.numpy.extract_atom("id"), 1)[:, 0]
        order = np.argsort(ids, kind="stable")  # the dump's order (sort id): the same sums
        x = local(lmp.numpy.extract_atom("x"), 3)[order]
        v = local(lmp.numpy.extract_atom("v"), 3)[order]
        sa = local(lmp.numpy.extract_compute("sa", lib.LMP_STYLE_ATOM, lib.LMP_TYPE_ARRAY),
                   6)[order]
        wall = local(lmp.numpy.extract_fix("target", lib.LMP_STYLE_ATOM, lib.LMP_TYPE_ARRAY),
                     8)[order]
        flat = insitu.frame_sums(
            self.insitu.grid, pos=x[:, :2], vel=v[:, :2],
            mass=local(lmp.numpy.extract_atom("rmass"), 1)[order, 0],
            radius=local(lmp.numpy.extract_atom("radius"), 1)[order, 0],
            pair_virial=sa[:, [0, 1, 3]], types=local(lmp.numpy.extract_atom("type"), 1)[order, 0],
            wall_force=wall[:, 1:3], wall_point=wall[:, 4:6],
            target_width=self.meta.target_width, margin=self.insitu.margin,
            control=self.insitu.control)
        if int(lmp.extract_setting("world_size")) > 1:
            from mpi4py import MPI

            total = np.empty_like(flat) if self.rank == 0 else None
            MPI.COMM_WORLD.Reduce(flat, total, op=MPI.SUM, root=0)
            flat = total
        if self.rank == 0:
            self.insitu.add(step, flat)
        return time.perf_counter() - t0

    def _insitu_save(self, state: dict) -> str | None:
        """Write the in-situ sums so far beside the checkpoint's restart file (rank 0) and
        name them in ``state``; return the name of the previous checkpoint's sums."""
        if self.insitu is None:
            return None
        old, name = state.get("insitu"), f"insitu.{state['step']}.h5"
        if self.rank == 0:
            self.insitu.save(self.run_dir / CHECKPOINTS_DIR / name, state["step"],
                             provenance.record(self.cfg, f"LAMMPS {self.lmp.version()}"))
        state["insitu"] = name
        return old

    def _insitu_saved(self, old: str | None, new: str | None) -> None:
        """Once state.json names the new sums: drop the old ones, and publish the new ones
        as the run directory's insitu.h5 (what the analysis reads)."""
        if new is None:
            return
        ckdir = self.run_dir / CHECKPOINTS_DIR
        if old and old != new:
            (ckdir / old).unlink(missing_ok=True)
        with atomic_file(self.run_dir / INSITU_FILE) as tmp:
            shutil.copyfile(ckdir / new, tmp)


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``mpiexec -n N python -m granjet.engines.lammps_driver RUN_DIR``."""
    p = argparse.ArgumentParser(prog="granjet.engines.lammps_driver")
    p.add_argument("run_dir")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    try:
        LammpsDriver(args.run_dir, resume=args.resume, progress=not args.no_progress).run()
    except GranjetError as exc:
        print(f"granjet: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except Stopped as stop:
        return 128 + stop.signum
    return 0


if __name__ == "__main__":
    sys.exit(main())
