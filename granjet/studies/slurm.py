"""A sweep's points as Slurm jobs: ``granjet sweep ... --submit slurm``, ``--status DIR``.

:func:`submit` writes two job scripts into ``OUT/slurm/`` from ``inputs/slurm/`` and
submits them with ``sbatch``:

- ``points.sh``: a job array, one task per point not yet analysed, each the point's
  ``granjet run`` into the sweep's own run directory (``OUT/<key=value,...>/seed-<s>/``,
  as a local sweep), output appended to ``seed-<s>.log`` beside it. A point with a run
  directory resumes it from its last checkpoint. The time limit's warning
  (``--signal=B:TERM@S``) makes the run checkpoint after its current chunk and stop (exit
  143); the task then puts itself back in the queue (``scontrol requeue``: the same job id,
  so the table job keeps waiting), and its next allocation resumes. A task that fails
  leaves ``seed-<s>.failed`` naming its exit status and log, as a local sweep does.
- ``table.sh``: the table (and for ``granjet paper`` the figures and index), with
  ``--dependency=afterany`` on the array: it runs once every task has ended, whether its
  point is done or failed (``granjet sweep ... --no-run``, ``granjet paper ... --no-run``).
  A point that only changes how another point's run is analysed (a bin-size study,
  :func:`granjet.studies.sweep.trajectory_of`) gets no task: the table job analyses it
  from that run's dumps first (``--analyse-shared``).

``OUT/slurm/submitted.json`` records the job ids and which task is which point;
:func:`point_states` reads it, asks ``squeue`` about the jobs, and reads the run
directories: every point is ``queued``, ``running``, ``stopped`` (a checkpoint, no job),
``done``, ``failed`` or ``todo``, and a point with no task of its own ``shared`` until the
table job has analysed it.
"""

from __future__ import annotations

import datetime
import json
import shlex
import shutil
import subprocess
from pathlib import Path

from granjet import config as config_mod
from granjet import rundir
from granjet.config.slurm import SlurmOptions
from granjet.deck.render import render
from granjet.errors import GranjetError, InputFileError
from granjet.files import read_json, write_json_atomic, write_text_atomic
from granjet.studies import sweep as sweep_mod
from granjet.studies.sweep import Point

#: where the job scripts, their output and the record go, under the sweep's directory
SLURM_DIR = "slurm"
RECORD = "submitted.json"
#: squeue's state codes -> a point's state
QUEUE_STATES = {"PD": "queued", "CF": "queued", "RQ": "queued", "RF": "queued",
                "RH": "queued", "R": "running", "CG": "running", "SI": "running",
                "SO": "running", "S": "running", "ST": "running"}


class SchedulerError(GranjetError):
    """sbatch or squeue is missing or refused."""


def check_sbatch() -> None:
    """Raise :class:`SchedulerError` if there is no sbatch to submit with."""
    if shutil.which("sbatch") is None:
        raise SchedulerError("--submit slurm: sbatch not found on PATH (run this on a Slurm "
                             "login node, or without --submit to run the points here)")


def _sbatch(script: Path, *options: str) -> str:
    """Submit ``script`` (with ``options`` before it); its job id."""
    check_sbatch()
    proc = subprocess.run(["sbatch", "--parsable", *options, str(script)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SchedulerError(f"--submit slurm: sbatch {script.name} refused: "
                             f"{(proc.stderr or proc.stdout).strip()}")
    return proc.stdout.strip().split(";")[0]


def _granjet() -> str:
    return " ".join(shlex.quote(str(a)) for a in sweep_mod.GRANJET)


def submit(base: config_mod.Config, points: list[Point], out: Path, table_args: list[str],
           options: SlurmOptions, what: str, name: str = "granjet", throttle: int = 0
           ) -> dict:
    """Submit the points not yet analysed as an array job and the table job after it.

    ``table_args``: the ``granjet`` arguments of the table job (``sweep ... --no-run``).
    ``throttle``: at most this many tasks at once (0: as many as Slurm allows).
    Returns the record written to ``OUT/slurm/submitted.json``.
    """
    check_sbatch()  # before anything is written
    out = Path(out).resolve()
    shared = sweep_mod.shared_points(base, points, out)
    todo = sweep_mod.prepare_points(base, [p for p in points if p not in shared], out,
                                    ranks=options.ntasks)
    where = out / SLURM_DIR
    where.mkdir(parents=True, exist_ok=True)
    q = shlex.quote
    tasks = [{"run_dir": q(str(p.run_dir(out))),
              "config": q(str(p.run_dir(out).parent / f"seed-{p.seed}.toml")),
              "log": q(str(sweep_mod.log_file(p, out))),
              "failed": q(str(sweep_mod.failed_file(p, out)))} for p, _ in todo]
    common = dict(what=what, name=name, slurm_dir=q(str(where)), sbatch=options.sbatch_lines(),
                  granjet=_granjet())
    record = {"submitted": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
              "what": what, "options": {**options.__dict__, "extra": list(options.extra)},
              "array_job": None, "table_job": None,
              "points": [{"point": p.slug, "seed": p.seed, "run_dir": str(p.run_dir(out)),
                          "task": next((k for k, (t, _) in enumerate(todo) if t == p), None),
                          **({"trajectory_of": str(shared[p].run_dir(out))} if p in shared
                             else {})}
                         for p in points]}
    dependency = []
    if todo:
        script = where / "points.sh"
        write_text_atomic(script, render(
            "slurm/points.sh.j2", tasks=tasks, ntasks=options.ntasks, time=options.time,
            signal=options.signal, max_requeues=options.max_requeues, throttle=throttle,
            srun_mpi=options.mpi, **common))
        record["array_job"] = _sbatch(script)
        dependency = [f"--dependency=afterany:{record['array_job']}"]
    script = where / "table.sh"
    if shared:  # analysed from their trajectories' dumps before the table, not simulated
        table_args = [*table_args, "--analyse-shared", "--jobs=1"]  # (its one task)
    write_text_atomic(script, render("slurm/table.sh.j2", time=options.time,
                                     table_args=" ".join(q(a) for a in table_args), **common))
    record["table_job"] = _sbatch(script, *dependency)
    write_json_atomic(where / RECORD, record)
    return record


def read_record(out: Path) -> dict:
    path = Path(out) / SLURM_DIR / RECORD
    if not path.exists():
        raise InputFileError(f"--status {out}: no sweep was submitted there ({path} is "
                             "missing; `granjet sweep ... --submit slurm --out DIR` writes it)")
    return read_json(path, "submission record")


def queue(job_ids: list[str]) -> dict[str, tuple[str, str]] | None:
    """``{job id: (state code, reason)}`` of the jobs still known to squeue (array tasks
    as ``<array>_<task>``); None if squeue cannot be asked."""
    ids = [j for j in job_ids if j]
    if not ids or shutil.which("squeue") is None:
        return None
    proc = subprocess.run(["squeue", "-h", "-r", "-j", ",".join(ids), "-o", "%i|%t|%r"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        # a job id squeue no longer knows makes it fail: ask one at a time
        if len(ids) > 1:
            found: dict = {}
            for j in ids:
                found.update(queue([j]) or {})
            return found
        return {} if "Invalid job id" in proc.stderr else None
    states = {}
    for line in proc.stdout.splitlines():
        job, state, reason = (line.split("|") + ["", ""])[:3]
        states[job.strip()] = (state.strip(), reason.strip())
    return states


def _progress(run_dir: Path) -> str:
    """The step a run directory's ledger reached, and its last checkpoint."""
    try:
        ledger = rundir.read_ledger(run_dir)
        step = int(ledger["step"][-1]) if len(ledger["step"]) else 0
    except (GranjetError, OSError, KeyError, IndexError, ValueError):
        return ""
    state = Path(run_dir) / "checkpoints" / "state.json"
    try:
        saved = json.loads(state.read_text())["step"]
    except (OSError, ValueError, KeyError):
        saved = None
    return f"step {step}" + (f", checkpoint {saved}" if saved is not None else "")


def point_states(out: Path) -> dict:
    """Every point of the sweep submitted in ``out``: its state, job id, progress and (if
    failed) log; and the table job's state (see the module)."""
    out = Path(out).resolve()
    record = read_record(out)
    array, table_job = record.get("array_job"), record.get("table_job")
    jobs = queue([array, table_job])
    rows = []
    for entry in record["points"]:
        p_dir = Path(entry["run_dir"])
        job = f"{array}_{entry['task']}" if array and entry["task"] is not None else ""
        disk = sweep_mod.run_status(p_dir)
        queued = (jobs or {}).get(job)
        if disk == "done":
            state = "done"
        elif entry.get("trajectory_of") and disk != "failed":
            # no task of its own: the table job analyses it from its trajectory's dumps
            state, job = "shared", table_job or ""
        elif queued is not None and queued[0] in QUEUE_STATES:
            state = QUEUE_STATES[queued[0]]
        else:
            state = disk  # failed, stopped (a checkpoint, no job) or todo
        row = {"point": entry["point"], "seed": entry["seed"], "state": state, "job": job,
               "run_dir": str(p_dir), "progress": _progress(p_dir)}
        if state == "shared":
            source = Path(entry["trajectory_of"])
            row["progress"] = f"from {source.parent.name}/{source.name}'s dumps, by the table job"
        if queued is not None and queued[1] not in ("", "None"):
            row["reason"] = queued[1]
        if state == "failed":
            row["log"] = str(p_dir.parent / f"{p_dir.name}.log")
            row["why"] = (p_dir.parent / f"{p_dir.name}.failed").read_text().strip()
        rows.append(row)
    table_state = ""
    if table_job:
        q = (jobs or {}).get(table_job)
        if q is not None:
            table_state = QUEUE_STATES.get(q[0], q[0].lower())
        elif (out / "sweep.csv").exists() or (out / "index.html").exists():
            table_state = "done"
        else:
            table_state = "ended"
    return {"points": rows, "array_job": array, "table_job": table_job,
            "table_state": table_state, "scheduler": jobs is not None,
            "submitted": record.get("submitted")}
