"""The LIGGGHTS run loop seen from granjet: render the inputs, run LIGGGHTS on a
pseudo-terminal, turn its ``GRANJET`` lines into ledger rows, checkpoints and finished
dump frames, and say what went wrong if it fails."""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import sys
import time
from pathlib import Path


from granjet import config as config_mod
from granjet.config.contact import grain_mass
from granjet.errors import EngineError, GranjetError, Stopped
from granjet.files import write_json_atomic
from granjet.rundir import (CHECKPOINTS_DIR, CONFIG_FILE, DUMPS_DIR, LEDGER_FILE, STATE_FILE,
                            ledger_header, ledger_line, read_run)
from granjet.engines.base import Engine
from granjet.engines.checkpoint import full_disk_error, load_state, truncate_after
from granjet.deck.liggghts import read_tile, schedule, write_inputs
from granjet.engines.liggghts.output import (_CHECKPOINT, _LEDGER, fill_pair_overlap,
    finish_dumps, last_error)
from granjet.engines.liggghts.process import (_read_lines, _spawn_pty, liggghts_binary,
    liggghts_version)
from granjet.progress import bar

class LiggghtsRun:
    """Runs the jet of one prepared run directory with LIGGGHTS."""

    def __init__(self, run_dir: str | Path, ranks: int = 1, resume: bool = False,
                 progress: bool = True):
        self.run_dir = Path(run_dir).resolve()
        self.cfg = config_mod.load(self.run_dir / CONFIG_FILE)
        self.meta = read_run(self.run_dir)
        self.ranks = int(ranks)
        self.resume = resume
        self.show_progress = progress
        self.sched = schedule(self.cfg, self.meta)
        # a planar stick run's dumps get omegaz = 0 for stuck grains (a round jet's dumps
        # have no spin column)
        self.stuck_spin = self.cfg.target.kind == "stick" and not self.cfg.axisymmetric
        # a round jet's frames get the disk's contact points (output.disk_contact_points)
        self.disk = ((0.5 * self.cfg.target_width, self.cfg.target.thickness)
                     if self.cfg.axisymmetric else None)

    # -- state ----------------------------------------------------------------------------
    def _load_state(self) -> dict | None:
        return load_state(self.run_dir, "liggghts") if self.resume else None

    def _fed(self, step: int) -> tuple[int, float, float]:
        """Grains, mass and mass above the flux line of the pieces fed at ``step``."""
        added = self.sched.feeds.get(step, [])
        if not added:
            return 0, 0.0, 0.0
        if not hasattr(self, "_tiles"):
            self._tiles = [read_tile(self.run_dir / t["file"]) for t in self.meta.tiles]
        n, mass, above = 0, 0.0, 0.0
        for b, k in added:
            t = self._tiles[k]
            m = grain_mass(0.5 * t["diameter"], sphere=self.cfg.axisymmetric)
            n += len(t["x"])
            mass += float(m.sum())
            above += float(m[t["y"] + b > self.meta.flux_line].sum())
        return n, mass, above

    # -- the command line ------------------------------------------------------------------
    def argv(self, deck: Path) -> list[str]:
        exe = liggghts_binary()
        args = [exe, "-in", deck.name, "-log", "log.liggghts", "-screen", "/dev/stdout",
                "-nocite"]
        if self.ranks > 1:
            mpirun = shutil.which("mpirun")
            if mpirun is None:
                raise GranjetError("run.ranks > 1 with LIGGGHTS needs OpenMPI's mpirun "
                                   "(apt-get install -y openmpi-bin)")
            extra = ["--allow-run-as-root"] if os.geteuid() == 0 else []
            return [mpirun, *extra, "--oversubscribe", "-np", str(self.ranks), *args]
        return args

    def run(self) -> dict:
        if self.ranks > 1:
            # Seen with Debian's LIGGGHTS 3.8 + OpenMPI: `read_dump ... add yes` (the feed)
            # segfaults in FixContactHistoryMesh::unpack_exchange when it migrates the new
            # grains to their ranks (the mesh target's contact history). Serial runs are fine.
            raise GranjetError(
                f"run.ranks = {self.ranks} with run.engine = 'liggghts': not supported; "
                "LIGGGHTS 3.8 crashes (segfault in FixContactHistoryMesh::unpack_exchange) "
                "when the feed adds grains under MPI with a mesh target. Run LIGGGHTS with "
                "ranks = 1, or use run.engine = 'lammps' for MPI")
        state = self._load_state()
        ckdir = self.run_dir / CHECKPOINTS_DIR
        ckdir.mkdir(exist_ok=True)
        (self.run_dir / DUMPS_DIR).mkdir(exist_ok=True)
        s = self.meta.steps
        kept = None  # the frame at the checkpoint's step, kept from LIGGGHTS's rewrite
        if state is None:
            start, restart = 0, None
            truncate_after(self.run_dir, -1)  # left by a run killed before its 1st checkpoint
            (self.run_dir / LEDGER_FILE).write_text(ledger_header() + "\n")
            state = dict(engine="liggghts", step=0, wall_seconds=0.0, atom_steps=0.0,
                         restart=None)
        else:
            start, restart = state["step"], f"{CHECKPOINTS_DIR}/{state['restart']}"
            truncate_after(self.run_dir, start)
            if start >= s["end"]:
                return state  # the run had finished
            kept = self._keep_frame(start)
        deck = write_inputs(self.run_dir, self.cfg, self.meta, start=start, restart=restart)
        argv = self.argv(deck)
        command = " ".join(shlex.quote(a) for a in argv)
        env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
                   OMPI_MCA_rmaps_base_oversubscribe="1")
        bar = self._progress(start, s["end"])
        last = dict(step=start, atoms=None, t=time.perf_counter())
        self._out_tail: list[str] = []
        done = {"flag": False}
        ledger_fh = open(self.run_dir / LEDGER_FILE, "a")

        def on_line(line: str) -> None:
            self._out_tail.append(line)
            del self._out_tail[:-200]
            m = _LEDGER.match(line)
            if m:
                self._restore_frame(kept)  # the first chunk's set-up has rewritten it
                step, atoms = int(float(m.group(1))), int(float(m.group(2)))
                mass, above, nin, wall, stray, f_target, f_feed = (
                    float(m.group(i)) for i in range(3, 10))
                atoms -= int(round(stray))
                now = time.perf_counter()
                n = step - last["step"]
                prev_atoms = last["atoms"] if last["atoms"] is not None else atoms
                dt_wall = now - last["t"]
                state["wall_seconds"] += dt_wall
                state["atom_steps"] += 0.5 * (prev_atoms + atoms) * n
                state["step"] = step
                # the deck prints the row before this step's feed (see the template)
                fed_n, fed_mass, fed_above = self._fed(step)
                atoms, mass, above = atoms + fed_n, mass + fed_mass, above + fed_above
                row = (step, step * self.meta.dt / self.meta.time_unit, atoms, mass, above,
                       self.sched.inserted_mass(step), int(round(nin)), max(0.0, wall),
                       float("nan"), f_target, f_feed, state["wall_seconds"],
                       state["atom_steps"])
                ledger_fh.write(ledger_line(row) + "\n")
                ledger_fh.flush()
                last.update(step=step, atoms=atoms, t=now)
                if bar is not None and n > 0:
                    bar.update(n)
                    bar.set_postfix_str(
                        f"t={step * self.meta.dt / self.meta.time_unit:.2f} D_tar/U0, "
                        f"{atoms} grains, "
                        f"{atoms * n / max(dt_wall, 1e-9) / 1e6:.1f} M atom-steps/s")
                return
            m = _CHECKPOINT.match(line)
            if m:
                step, name = int(m.group(1)), m.group(2)
                old = state.get("restart")
                state.update(restart=name, checkpoint_step=step, step=step)
                write_json_atomic(ckdir / STATE_FILE, state)
                if old and old != name:
                    (ckdir / old).unlink(missing_ok=True)
                finish_dumps(self.run_dir, self.meta.avg_start_step, upto=step,
                             stick=self.stuck_spin, disk=self.disk)
                return
            if line.startswith("GRANJET done"):
                done["flag"] = True

        try:
            with open(self.run_dir / "liggghts.out", "ab") as out_file:
                proc, master = _spawn_pty(argv, self.run_dir, env)
                try:
                    _read_lines(master, proc, on_line, out_file)
                    rc = proc.wait()
                except KeyboardInterrupt as exc:
                    os.killpg(proc.pid, signal.SIGINT)
                    try:
                        proc.wait(timeout=10)
                    except Exception:
                        os.killpg(proc.pid, signal.SIGKILL)
                        proc.wait()
                    signum = getattr(exc, "signum", signal.SIGINT)
                    print(f"\ngranjet: stopped by {signal.Signals(signum).name}; resume from "
                          f"the last checkpoint with: granjet run --resume {self.run_dir}",
                          file=sys.stderr)
                    raise Stopped(signum, told=True) from None
                finally:
                    os.close(master)
        finally:
            ledger_fh.close()
            self._restore_frame(kept)
            if bar is not None:
                bar.close()
        finish_dumps(self.run_dir, self.meta.avg_start_step, stick=self.stuck_spin,
                     disk=self.disk)
        if rc == 0 and done["flag"]:
            fill_pair_overlap(self.run_dir)
        if rc != 0 or not done["flag"]:
            message = last_error("\n".join(self._out_tail)) or self._log_error()
            if message is None:
                message = ("LIGGGHTS stopped without an ERROR line; last output: "
                           + " | ".join(ln for ln in self._out_tail[-3:] if ln.strip()))
            error = EngineError("run", command, message, run_dir=self.run_dir, returncode=rc)
            full = full_disk_error(self.run_dir, error, state if state.get("restart") else None)
            raise full or error
        return state

    # -- the frame at a resumed run's first step ------------------------------------------
    def _keep_frame(self, start: int) -> tuple[Path, Path] | None:
        """Put the dump frame at ``start`` (a checkpoint's step) aside before LIGGGHTS
        resumes there; return (frame, copy), or None if there is no such frame.

        A resumed deck defines the dump before its first run, and LIGGGHTS 3.8 writes a
        frame at a run's set-up when its step is a multiple of the dump's interval (its
        dump_modify has no ``delay``). That frame would replace the one the stopped run
        wrote, and it is not the same: the checkpoint comes after that step's feed and
        stray removal, the frame before them. :meth:`_restore_frame` puts the original
        back once the first chunk has run. A copy left by a resume killed in between is the
        original (the rewrite is never copied), so it wins over the frame in dumps/.
        """
        frame = self.run_dir / DUMPS_DIR / f"dump.{start}.txt"
        copy = self.run_dir / CHECKPOINTS_DIR / f"frame.{start}.txt"
        for other in copy.parent.glob("frame.*.txt"):  # of an older checkpoint: stale
            if other != copy:
                other.unlink()
        if copy.exists():
            return frame, copy
        if not frame.exists():
            return None
        os.replace(frame, copy)
        return frame, copy

    @staticmethod
    def _restore_frame(kept: tuple[Path, Path] | None) -> None:
        if kept is not None and kept[1].exists():
            os.replace(kept[1], kept[0])

    def _log_error(self) -> str | None:
        log = self.run_dir / "log.liggghts"
        if log.exists():
            return last_error(log.read_text(errors="replace"))
        return None

    def _progress(self, start: int, end: int):
        if not self.show_progress:
            return None

        return bar(end, start, f"{self.cfg.target.kind} jet (LIGGGHTS)")


def run_liggghts(run_dir: str | Path, ranks: int = 1, resume: bool = False,
                 progress: bool = True) -> dict:
    """Run a prepared run directory with LIGGGHTS; return the final state.

    Parameters
    ----------
    run_dir : path
        Prepared by :func:`granjet.deck.prepare.prepare` (config.toml, run.json, tile.data).
    ranks : int
        MPI ranks (OpenMPI's ``mpirun``) or 1 for a serial run.
    resume : bool
        Continue from the last checkpoint (``checkpoints/state.json``).
    progress : bool
        Show a tqdm progress bar on stderr.

    Raises
    ------
    EngineError
        With LIGGGHTS's own last ERROR line, if it fails.
    """
    return LiggghtsRun(run_dir, ranks=ranks, resume=resume, progress=progress).run()


class LiggghtsEngine(Engine):
    """LIGGGHTS 3.8 as a subprocess (:class:`LiggghtsRun`); serial only (see the module
    docstring: its feed crashes under MPI)."""

    name = "liggghts"
    supports_mpi = False

    def version(self) -> str:
        return liggghts_version()

    def run(self, run_dir: str | Path, ranks: int = 1, resume: bool = False) -> None:
        run_liggghts(run_dir, ranks=ranks, resume=resume)
