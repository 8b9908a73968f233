"""The Slurm settings of a submitted sweep without a scheduler (granjet.config.slurm):
the ``[slurm]`` section is read and checked and is no part of the run's config; a
submission without sbatch says so. (The submission itself: tests/test_slurm.py.)"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from granjet import config
from granjet.config import slurm
from granjet.errors import ConfigError

JET = Path(__file__).parent / "data" / "slurm_jet.toml"


def test_slurm_section_is_read_checked_and_no_part_of_the_run(tmp_path):
    path = tmp_path / "jet.toml"
    path.write_text(JET.read_text() + '\naccount = "proj-1"\nextra = ["--mem=2G", "qos=low"]\n')
    options = slurm.from_file(path)
    assert (options.time, options.signal, options.max_requeues, options.account) == \
        ("1", 20, 20, "proj-1")
    assert options.sbatch_lines() == ["--account=proj-1", "--mem=2G", "--qos=low"]
    assert config.load(path) == config.load("small").replace(**{"time.average": 12.0,
                                                               "output.dump_interval": 0.25})
    # flags win over the file; a bad value names the setting and what is allowed
    assert slurm.merged(options, time="2:00:00", ntasks=None).time == "2:00:00"
    for name, value, message in (("time", "soon", "[slurm] time = 'soon': must be a Slurm "
                                  "time limit"),
                                 ("ntasks", 0, "[slurm] ntasks = 0: must be an integer >= 1"),
                                 ("walltime", "1", "[slurm] walltime: unknown setting")):
        path.write_text(f"[slurm]\n{name} = {value!r}\n".replace("'", '"'))
        with pytest.raises(ConfigError, match=re.escape(message)):
            slurm.from_file(path)


def test_submit_without_sbatch_says_so(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no sbatch, no squeue
    proc = subprocess.run([sys.executable, "-m", "granjet.cli", "sweep", "small", "--set",
                           "jet.width=12", "--out", str(tmp_path / "s"), "--submit", "slurm"],
                          capture_output=True, text=True)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "sbatch not found on PATH" in proc.stderr, proc.stderr
    assert not (tmp_path / "s").exists()  # nothing written


def _paper_pack_script(tmp_path) -> str:
    from granjet.studies import paper

    paper.write_job(tmp_path / "job", progress=lambda m: None,
                    source=config.EXAMPLES / "small.toml")
    return (tmp_path / "job" / "pack.sh").read_text()


def test_the_paper_pack_job_requeues_itself_as_a_sweeps_points_do(tmp_path):
    """pack.sh and job.sh (``granjet paper --scale paper``) ask for the time limit's
    warning and may be requeued, with the sweeps' defaults (SIGTERM 300 s before, 20
    requeues: job.sh no longer submits itself anew without a cap), and their
    trap-and-requeue block is the points' one (one macro, inputs/slurm/requeue.sh.j2)."""
    from granjet.deck.render import render

    pack = _paper_pack_script(tmp_path)
    job = (tmp_path / "job" / "job.sh").read_text()
    for script in (pack, job):
        for line in ("#SBATCH --signal=B:TERM@300", "#SBATCH --requeue",
                     "#SBATCH --open-mode=append",  # a requeued job's log goes on, not anew
                     "trap 'kill -TERM $pid 2>/dev/null' TERM",
                     'if [ $status -eq 143 ] && [ "${SLURM_RESTART_COUNT:-0}" -lt 20 ]; then',
                     '    scontrol requeue "$SLURM_JOB_ID" && exit 0'):
            assert line + "\n" in script, line
        assert subprocess.run(["bash", "-n"], input=script, text=True).returncode == 0
    assert "srun granjet run --resume run &\n" in job and 'sbatch "$SLURM' not in job
    task = {"run_dir": "r", "config": "c", "log": "l", "failed": "f"}
    points = render("slurm/points.sh.j2", tasks=[task], ntasks=1, time="1", signal=300,
                    max_requeues=20, throttle=0, srun_mpi="", what="w", name="n",
                    slurm_dir="s", sbatch=[], granjet="granjet")

    def block(script):  # from the trap to the failed requeue's advice, which differs
        start = script.index("trap ")
        return script[start:script.index("scontrol requeue failed", start)].replace(
            ' >>"$LOG"', "")

    assert block(pack) == block(points) == block(job)


@pytest.mark.parametrize("restarts,requeued", [(0, True), (20, False)])
def test_the_pack_scripts_trap_passes_sigterm_on_and_requeues_at_most_20_times(
        tmp_path, restarts, requeued):
    """The rendered pack.sh run by bash, with a stand-in ``granjet`` (it waits; SIGTERM
    makes it exit 143, as the packing does) and ``scontrol`` (it records its arguments):
    SIGTERM to the script reaches the run, and a 143 requeues the job while it has
    requeues left (SLURM_RESTART_COUNT < 20), else the script exits 143."""
    import os
    import signal
    import time

    venv, job = tmp_path / "venv", tmp_path / "job"
    (venv / "bin").mkdir(parents=True)
    (venv / "bin" / "activate").write_text(f'PATH="{venv / "bin"}:$PATH"\n')
    for name, body in (("granjet", "trap 'echo granjet got TERM; exit 143' TERM\n"
                                    "touch started; while :; do sleep 0.1; done"),
                       ("scontrol", f'echo "$@" > "{tmp_path / "scontrol.args"}"')):
        (venv / "bin" / name).write_text(f"#!/bin/bash\n{body}\n")
        (venv / "bin" / name).chmod(0o755)
    _paper_pack_script(tmp_path)  # writes job/pack.sh
    env = {**os.environ, "GRANJET_VENV": str(venv), "SLURM_SUBMIT_DIR": str(job),
           "SLURM_JOB_ID": "41", "SLURM_RESTART_COUNT": str(restarts)}
    with open(tmp_path / "out.log", "w") as out:
        proc = subprocess.Popen(["bash", str(job / "pack.sh")], env=env, stdout=out,
                                stderr=subprocess.STDOUT)
        deadline = time.time() + 30
        while not (job / "started").exists():
            assert time.time() < deadline and proc.poll() is None, \
                (tmp_path / "out.log").read_text()
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)  # --signal=B:TERM: to the batch shell alone
        status = proc.wait(timeout=30)
    log = (tmp_path / "out.log").read_text()
    assert "granjet got TERM" in log and "ended with exit status 143" in log, log
    if requeued:
        assert status == 0 and "requeued at" in log, log
        assert (tmp_path / "scontrol.args").read_text().split() == ["requeue", "41"]
    else:
        assert status == 143 and not (tmp_path / "scontrol.args").exists(), log
