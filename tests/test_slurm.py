"""Sweeps on a real Slurm: ``granjet sweep ... --submit slurm`` on the one-node cluster of
``tests/slurm/cluster.sh`` (the ``slurm_cluster`` fixture, tests/conftest.py).

The jet of ``tests/data/slurm_jet.toml`` (the small example averaged longer, about a
minute in the engine on a free core) needs more than its first one-minute allocation: the
time limit's warning (``--signal=B:TERM@20``, from the file's ``[slurm]`` section; Slurm
sends it at its next look at the time limits, about 30 s into the job here) stops it with
a checkpoint, the array task requeues itself, and the next allocation resumes it. Once
the first requeue has happened, the test raises the task's limit to 15 min (``scontrol
update``) so that the rest ends in the next allocation however loaded the machine is.
A serial run resumed from a checkpoint is the run never stopped, bit for bit
(tests/test_reliability.py), so the point's dumps, ledger, summary and fields must equal
those of the same config run here without a stop. A second point, whose run directory is
broken, fails: it is reported failed with its log, and the table job after the array
still runs.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from granjet import config
from granjet.packing import packing_for
from granjet.studies.slurm import point_states

from granjet.workflow import run

from test_launcher import TINY  # the tiny jet of the launcher tests
from test_reliability import assert_same_run

pytestmark = [pytest.mark.slurm, pytest.mark.lammps]

JET = Path(__file__).parent / "data" / "slurm_jet.toml"
GRANJET = [sys.executable, "-m", "granjet.cli"]
#: the whole sweep, allocations and requeues included, must end by then (it takes 2-4 min
#: on a free 2-core machine)
PATIENCE = 12 * 60


def granjet(*args, check=True) -> subprocess.CompletedProcess:
    proc = subprocess.run([*GRANJET, *map(str, args)], capture_output=True, text=True)
    if check:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def timeline(log: Path) -> list[str]:
    """The lines of a point's log that say when what happened to it."""
    keep = ("allocation", "requeued", "stopped by", "resum", "analysing", "engine:")
    return [ln for ln in log.read_text().splitlines() if any(k in ln for k in keep)]


def test_a_sweep_outlives_its_time_limit_and_a_failed_point(slurm_cluster, lammps_available,
                                                            tmp_path):
    cfg = config.load(JET)
    packing_for(cfg)  # made once, before the clock starts (a run that makes it would be
    # stopped in the middle of it by the first time limit)
    out = tmp_path / "sweep"
    broken = out / "jet.width=12" / "seed-8"  # the second point: a run.json that is no JSON
    broken.mkdir(parents=True)
    (broken / "run.json").write_text("{ not json")

    t0 = time.time()
    submitted = granjet("sweep", JET, "--set", "jet.width=12", "--seeds", 2, "--out", out,
                        "--submit", "slurm")
    assert re.search(r"job array \d+ \(2 points\), table job \d+ after it", submitted.stdout)
    # the same config, never stopped, beside it (the cluster's 2 CPUs are its own)
    with open(tmp_path / "reference.log", "w") as fh:
        reference = subprocess.Popen([*GRANJET, "run", JET, "--out", tmp_path / "reference"],
                                     stdout=fh, stderr=fh)
    point_log = out / "jet.width=12" / "seed-7.log"
    seen, extended = [], False
    while True:
        states = point_states(out)
        if not extended and point_log.exists() and "requeued at" in point_log.read_text():
            # the first allocation ended at its time limit; give the next ones time to
            # finish on a loaded machine (on a free one 2 allocations of 1 min suffice)
            job = f"{states['array_job']}_0"
            subprocess.run(["scontrol", "update", f"JobId={job}", "TimeLimit=15"], check=True)
            extended = True
        now = [(r["seed"], r["state"]) for r in states["points"]] + [
            ("table", states["table_state"])]
        if not seen or seen[-1][1] != now:
            seen.append((round(time.time() - t0), now))
        if states["table_state"] in ("done", "ended"):
            break
        assert time.time() - t0 < PATIENCE, f"the sweep did not end in time: {seen}"
        time.sleep(3)
    assert reference.wait(timeout=PATIENCE) == 0, (tmp_path / "reference.log").read_text()
    print("\nstates (seconds since the submission):", *seen, sep="\n  ")
    print("point seed 7:", *timeline(point_log), sep="\n  ")

    done, failed = states["points"]
    assert (done["seed"], done["state"]) == (7, "done"), seen
    allocations = re.findall(r"allocation (\d+), on", point_log.read_text())
    assert len(allocations) >= 2, f"the run fitted in one allocation: {timeline(point_log)}"
    assert point_log.read_text().count("stopped by SIGTERM at step") >= 1
    # bitwise the uninterrupted run (test_reliability's comparison)
    ref = tmp_path / "reference"
    assert_same_run(Path(done["run_dir"]), (ref, json.loads((ref / "summary.json").read_text())),
                    f"(over {len(allocations)} Slurm allocations)")

    assert (failed["seed"], failed["state"]) == (8, "failed"), seen
    assert "exit status" in failed["why"] and Path(failed["log"]).exists()
    assert "run.json" in Path(failed["log"]).read_text()  # the reason, in its log
    # the table job ran after both, with the failed point in it
    table = json.loads((out / "sweep.json").read_text())
    assert [(r["seed"], r["status"]) for r in table["rows"]] == [(7, "done"), (8, "failed")]
    assert table["rows"][1]["log"] == failed["log"]

    shown = granjet("sweep", "--status", out).stdout
    assert re.search(r"jet\.width=12\s+7 done\s+\d+_0", shown), shown
    assert re.search(r"jet\.width=12\s+8 failed\s+\d+_1 .*exit status", shown), shown


def wait_for(out: Path, t0: float) -> dict:
    """Poll ``point_states(out)`` until the table job has ended; the last states."""
    while True:
        states = point_states(out)
        if states["table_state"] in ("done", "ended"):
            return states
        assert time.time() - t0 < PATIENCE, f"the sweep did not end in time: {states}"
        time.sleep(3)


@pytest.mark.mpi
def test_a_two_rank_point_under_srun_is_the_np_2_run(slurm_cluster, lammps_available,
                                                     tmp_path):
    """``--ntasks 2 --mpi pmi2``: the task's ``srun --mpi=pmi2`` starts 2 granjet processes,
    the wheel's MPICH takes its ranks from Slurm's PMI-2, and together they are the 2
    ranks of one run: the run ``granjet run --np 2`` makes (the wheel's mpiexec), byte
    for byte (dumps, ledger, summary, fields)."""
    tiny = tmp_path / "tiny.toml"
    tiny.write_text(config.load("small").replace(**TINY).to_toml())
    reference = run.run(tiny, out=tmp_path / "np2", ranks=2)  # first: the 2 CPUs are its
    out = tmp_path / "mpi"
    t0 = time.time()
    granjet("sweep", tiny, "--set", "jet.width=10", "--out", out, "--submit", "slurm",
            "--ntasks", 2, "--mpi", "pmi2", "--time", 15)
    (point,) = wait_for(out, t0)["points"]
    log = Path(point["run_dir"]).parent / "seed-7.log"
    assert point["state"] == "done", log.read_text()
    assert "on 2 rank(s)" in log.read_text()
    assert_same_run(Path(point["run_dir"]),
                    (reference, json.loads((reference / "summary.json").read_text())),
                    "(srun --mpi=pmi2 -n 2 in a job, against --np 2)")


#: docs/cluster.md's single-run batch script, as the doc gives it
DOC = Path(__file__).resolve().parent.parent / "docs" / "cluster.md"
DOC_SECTION = "## A Slurm batch script that resumes when resubmitted"


def doc_job_script() -> str:
    """The first ``bash`` block under :data:`DOC_SECTION` of docs/cluster.md."""
    text = DOC.read_text()
    section = text[text.index(DOC_SECTION):]
    body = section[section.index("```bash\n") + len("```bash\n"):]
    return body[:body.index("\n```")] + "\n"


def test_the_docs_single_run_script_resubmits_itself_until_the_run_is_done(
        slurm_cluster, lammps_available, tmp_path):
    """docs/cluster.md's batch script for one long run, submitted as the doc says
    (``sbatch job.sh``), with only what this machine needs changed: 1 task (not 64), a
    one-minute limit whose warning (``--signal=TERM@50``, not B:, so Slurm signals srun's
    task, the run) comes at Slurm's first look at the limits 10 s into the job, no
    ``module load``, this venv. The jet (the small example averaged 6 D_tar/U0, about
    40 s in the engine on a free core) outlasts its first allocation: SIGTERM stops it
    with a checkpoint, exit 143, the script submits itself again (a new job), and the next
    job resumes it, until it is complete. Its dumps, ledger, summary and fields equal those
    of the same config run here without a stop. (A warning that comes in the analysis
    stops that too, exit 143, and the next job redoes it; one that comes after the run has
    ended costs one more job, which says the run is complete. Once the run is simulated
    the test raises the jobs' limit to 15 min, so that the analysis ends on a loaded
    machine too.)"""
    script = doc_job_script()
    changes = {"#SBATCH --ntasks=64": "#SBATCH --ntasks=1",
               "#SBATCH --time=12:00:00": "#SBATCH --time=1",
               "#SBATCH --signal=TERM@300": "#SBATCH --signal=TERM@50",
               'source "$HOME/granjet/.venv/bin/activate"':
                   f'source "{Path(sys.prefix) / "bin" / "activate"}"'}
    for old, new in changes.items():
        assert old in script, f"docs/cluster.md's script changed: no {old!r}"
        script = script.replace(old, new)
    module = next(ln for ln in script.splitlines() if ln.startswith("module load"))
    script = script.replace(module + "\n", "")
    cfg = config.load(JET).replace(**{"time.average": 6.0})
    (tmp_path / "jet.toml").write_text(cfg.to_toml())
    (tmp_path / "job.sh").write_text(script)
    packing_for(cfg)  # before the clock starts, as in the sweep test
    t0 = time.time()
    first = subprocess.run(["sbatch", "job.sh"], cwd=tmp_path, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    with open(tmp_path / "reference.log", "w") as fh:
        reference = subprocess.Popen([*GRANJET, "run", tmp_path / "jet.toml", "--out",
                                      tmp_path / "reference"], stdout=fh, stderr=fh)
    run_dir = tmp_path / "runs" / "jet"
    extended = set()
    while True:
        queued = subprocess.run(["squeue", "-h", "-o", "%i"], capture_output=True,
                                text=True).stdout.split()
        done = (run_dir / "summary.json").exists() and "analysis" in json.loads(
            (run_dir / "summary.json").read_text())
        if done and not queued:
            break
        if (run_dir / "run.json").exists() and json.loads(
                (run_dir / "run.json").read_text())["status"] == "complete":
            # simulated: give the analysis (half a minute or more on a loaded machine,
            # longer than a one-minute job leaves it) the time it needs
            for job in set(queued) - extended:
                subprocess.run(["scontrol", "update", f"JobId={job}", "TimeLimit=15"])
                extended.add(job)
        assert time.time() - t0 < PATIENCE, f"not done in time; jobs {queued}"
        time.sleep(3)
    assert reference.wait(timeout=PATIENCE) == 0, (tmp_path / "reference.log").read_text()
    logs = sorted(tmp_path.glob("granjet-*.log"), key=lambda p: int(p.stem.split("-")[1]))
    texts = [p.read_text() for p in logs]
    print(f"\n{len(logs)} jobs in {time.time() - t0:.0f} s:",
          *[f"{p.name}: {' | '.join(timeline(p)) or p.read_text()[-300:]}" for p in logs],
          sep="\n  ")
    assert len(logs) >= 2, f"the run fitted in one job: {texts}"
    # every job but the last ended at its warning (exit 143: stopped with a checkpoint, or
    # in the analysis, which a resume redoes) and submitted the next; the last did not
    for name, text in zip(logs[:-1], texts[:-1]):
        assert re.search(r"Exited with exit code 143|task 0: Terminated", text), (name, text)
        assert "Submitted batch job" in text, (name, text)
    assert "Submitted batch job" not in texts[-1], texts[-1]
    assert any("stopped by SIGTERM at step" in t for t in texts), texts  # mid-run
    assert json.loads((run_dir / "run.json").read_text())["status"] == "complete"
    ref = tmp_path / "reference"
    assert_same_run(run_dir, (ref, json.loads((ref / "summary.json").read_text())),
                    f"(over {len(logs)} jobs of the docs' script)")


#: the paper job's test: the tiny jet fed from a packing of this period (d), made afresh:
#: ``scancel``, 2100 disks (20 s on a free core, about 1 min on this loaded machine);
#: ``time_limit``, 4200 disks (50 s on a free core, 3-4 min here), which outlasts a
#: 1-min allocation whenever Slurm's warning comes in it
PAPER_PACKING = {"scancel": 200.0, "time_limit": 400.0}


def scontrol_job(job: str) -> dict[str, str]:
    """``scontrol show job``'s fields of ``job`` (kept 10 min after it ended: MinJobAge)."""
    text = subprocess.run(["scontrol", "show", "job", "-o", job], capture_output=True,
                          text=True, check=True).stdout
    return dict(re.findall(r"(\w+)=(\S*)", text))


@pytest.mark.parametrize("signal_by", ["scancel", pytest.param("time_limit",
                                                               marks=pytest.mark.long)])
def test_the_paper_job_packs_on_one_task_requeues_at_its_limit_then_runs(
        slurm_cluster, lammps_available, tmp_path, monkeypatch, signal_by):
    """``granjet paper --scale paper``'s scripts, on the tiny jet: submit.sh queues pack.sh
    (one task: packing, tiles, decks, ``--prepare-only``) and job.sh after it (afterok),
    which runs the prepared directory to the end and analyses it.

    The packing (made afresh in an empty ``GRANJET_CACHE``) is stopped by a SIGTERM to
    pack.sh's shell alone, as its time limit's warning (``--signal=B:TERM``) sends it:
    the script passes it on; the packing saves its newest relaxation at once and exits
    143; the job requeues itself (the same job id) and its next allocation resumes the
    packing from that save. Meanwhile job.sh waits (pending, reason Dependency: its
    afterok survives the requeue) and runs once pack.sh has succeeded.

    ``scancel`` (the suite's, about 2 min here): the test sends that SIGTERM (``scancel
    --batch --signal=TERM``) once the packing has reported a relaxation.
    ``time_limit`` (``-m long``, 5 min here): Slurm sends it, pack.sh's limit being 1 min
    (the test's one change to the script: the paper's is hours) and its warning
    ``--signal=B:TERM@50`` (it comes at Slurm's first look at the limits, up to 30 s into
    the job). A warning that comes before the first relaxation has ended saves nothing
    and costs one more allocation; once one saved, the test raises pack.sh's limit to
    15 min, so that the rest ends in the next allocation however loaded the machine is."""
    from granjet.studies import paper

    tiny = tmp_path / "tiny.toml"
    tiny.write_text(config.load("small").replace(
        **TINY, **{"jet.repeat_length": PAPER_PACKING[signal_by]}).to_toml())
    job = tmp_path / "job"
    paper.write_job(job, progress=lambda m: None, source=tiny)
    pack = (job / "pack.sh").read_text()
    assert "#SBATCH --ntasks=1" in pack
    if signal_by == "time_limit":
        limit = re.search(r"#SBATCH --time=\d+:00:00\n", pack).group(0)
        pack = pack.replace(limit, "#SBATCH --time=1\n").replace("--signal=B:TERM@300",
                                                                 "--signal=B:TERM@50")
        (job / "pack.sh").write_text(pack)
    monkeypatch.setenv("GRANJET_VENV", sys.prefix)  # the jobs inherit the environment
    monkeypatch.setenv("GRANJET_CACHE", str(tmp_path / "cache"))  # the packing to make
    t0 = time.time()
    submitted = subprocess.run(["bash", str(job / "submit.sh")], capture_output=True,
                               text=True, timeout=60)
    assert submitted.returncode == 0, submitted.stdout + submitted.stderr
    pack_id, run_id = re.search(r"pack job (\d+), run job (\d+)", submitted.stdout).groups()
    # the same packing never stopped, beside it, in a cache of its own
    with open(tmp_path / "reference.log", "w") as fh:
        reference = subprocess.Popen([*GRANJET, "run", tiny, "--out", tmp_path / "reference",
                                      "--prepare-only"], stdout=fh, stderr=fh,
                                     env={**os.environ,
                                          "GRANJET_CACHE": str(tmp_path / "cache-ref")})
    pack_log = job / f"granjet-pack-{pack_id}.log"
    signalled, extended, waiting = signal_by != "scancel", signal_by != "time_limit", []
    while True:
        queue = subprocess.run(["squeue", "-h", "-j", f"{pack_id},{run_id}", "-o", "%i %T %r"],
                               capture_output=True, text=True).stdout
        states = {ln.split()[0]: ln.split()[1:] for ln in queue.splitlines()}
        text = pack_log.read_text() if pack_log.exists() else ""
        if not signalled and "packing: compressed to phi" in text:
            subprocess.run(["scancel", "--batch", "--signal=TERM", pack_id], check=True)
            signalled = True
        if not extended and "saved after relaxation" in text:
            subprocess.run(["scontrol", "update", f"JobId={pack_id}", "TimeLimit=15"],
                           check=True)
            extended = True
        if states.get(pack_id, [""])[0] in ("PENDING", "REQUEUED") and "requeued at" in text:
            waiting.append(states.get(run_id))  # job.sh, while pack.sh is between allocations
        if not queue.strip():
            break
        assert time.time() - t0 < PATIENCE, f"the paper's jobs did not end in time: {queue}"
        time.sleep(1)
    text = pack_log.read_text()
    print(f"\npack.sh and job.sh in {time.time() - t0:.0f} s; pack.sh's log:",
          *[ln for ln in text.splitlines() if "FIRE steps" not in ln], sep="\n  ")
    # stopped by the warning with its progress saved, requeued, resumed from that save
    stops = re.findall(r"packing: stopped by SIGTERM, saved after relaxation (\d+) in (\S+);",
                       text)
    assert stops, text
    saved, partial = stops[-1]
    assert f"resumed from {partial} after {saved} relaxations" in text, text
    assert "requeued at" in text and "allocation 2, on" in text, text
    # granjet said it in one line (no second "granjet: stopped by ...") and exited 143
    assert "ended with exit status 143" in text and "granjet: stopped by" not in text, text
    assert "prepared (packing, tiles, decks)" in text, text
    assert not Path(partial).exists()  # the packing is whole: its checkpoint is gone
    # resumed to the same bits: its tiles are those of the packing never stopped
    assert reference.wait(timeout=PATIENCE) == 0, (tmp_path / "reference.log").read_text()
    tiles = sorted(p.name for p in (job / "run").glob("tile.*.data"))
    assert tiles and tiles == sorted(p.name for p in (tmp_path / "reference").glob("tile.*"))
    for name in tiles:
        assert (job / "run" / name).read_bytes() == (tmp_path / "reference" / name
                                                      ).read_bytes(), name
    packed, ran = scontrol_job(pack_id), scontrol_job(run_id)
    assert int(packed["Restarts"]) >= 1 and packed["JobState"] == "COMPLETED", packed
    # job.sh waited through the requeue on its dependency, and ran after pack.sh's end
    assert waiting and all(w == ["PENDING", "Dependency"] for w in waiting), waiting
    assert ran["JobState"] == "COMPLETED" and ran["StartTime"] >= packed["EndTime"], ran
    run_log = (job / f"granjet-{run_id}.log").read_text()
    meta = json.loads((job / "run" / "run.json").read_text())
    assert meta["status"] == "complete", run_log
    summary = json.loads((job / "run" / "summary.json").read_text())
    assert summary["analysis"]["psi0_deg"] > 0 and summary["seed"] == config.load(tiny).seed
