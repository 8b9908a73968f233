"""Sweeps and the paper's studies: grids, tables, fits, a killed and resumed sweep, a
failed point reported, and the paper command's figures and index page."""

from __future__ import annotations

import csv
import json
import math
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from granjet import config
from granjet.studies import figures as studies
from granjet.analysis.pipeline import dead_zone_height
from granjet.errors import ConfigError
from granjet.studies.sweep import Point, average, grid, parse_set, run_order

# A jet small and short enough for a test: D_jet = 10 d for 2 D_tar/U0 (about 20 s a run).
TINY = """seed = 7
[jet]
width = 10.0
[time]
transient = 1.0
average = 1.0
[output]
checkpoint_interval = 0.5
[analysis]
blocks = 2
"""


def _granjet(*args, cwd=None, timeout=600):
    return subprocess.run([sys.executable, "-m", "granjet.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


# -- the grid --------------------------------------------------------------------------

def test_grid_is_the_product_times_the_seeds():
    points = grid({"jet.width": [10, 12], "grains.friction": [0.0, 0.5]}, [1, 2])
    assert len(points) == 8
    assert points[0] == Point((("jet.width", 10), ("grains.friction", 0.0)), 1)
    assert points[1].seed == 2 and points[1].values == points[0].values
    assert points[-1].slug == "jet.width=12,grains.friction=0.5"
    assert points[-1].run_dir("S").as_posix() == "S/jet.width=12,grains.friction=0.5/seed-2"
    # nothing varied: the replicas' layout
    assert grid({}, [3])[0].run_dir("S").as_posix() == "S/seed-3"


def test_points_that_are_one_config_share_a_name():
    base = config.load()
    a = Point((("jet.width", 14.0), ("target.width_ratio", 1.0)), 1).canonical(base)
    b = Point((("grains.friction", 0.2), ("jet.width", 14.0)), 1).canonical(base)
    assert a == b == Point((("jet.width", 14.0),), 1)
    assert a.config(base) == Point((("jet.width", 14.0),), 1).config(base)


@pytest.mark.parametrize("text, message", [
    ("jet.width", "must be KEY=V1,V2"),
    ("jet.widht=10", "jet.widht: unknown setting"),
    ("nosuch.key=1", "nosuch.key: unknown setting (nosuch is not a section"),
    ("jet.width=2", "jet.width = 2: must be in [4, 2000]"),
    ("target.kind=slip,glue", "target.kind = 'glue': must be one of"),
    ("jet.width=10,10", "listed twice"),
    ("seed=1,2", "seeds come from --seeds"),
])
def test_bad_set_names_the_setting(text, message):
    with pytest.raises(ConfigError, match=None) as exc:
        parse_set(text, config.load())
    assert message in str(exc.value)


def test_parse_set_types_the_values():
    assert parse_set("jet.width=10,12.5", config.load()) == ("jet.width", [10, 12.5])
    assert parse_set("target.kind=slip,stick", config.load())[1] == ["slip", "stick"]


# -- tables and fits on numbers with a known answer ---------------------------------------

def test_average_over_seeds():
    rows = [{"k": 1, "seed": s, "status": "done", "psi0_deg": v, "psi0_err_deg": 0.1,
             "target_width": 10.0, "grain_to_target": 0.1, "psi0_euler_deg": 54.0}
            for s, v in ((1, 50.0), (2, 52.0), (3, 51.0))]
    rows.append({"k": 1, "seed": 4, "status": "failed"})
    rows.append({"k": 2, "seed": 1, "status": "todo"})
    g = average(rows, ["k"])
    assert [p["k"] for p in g] == [1, 2]
    assert g[0]["seeds"] == [1, 2, 3] and g[0]["failed"] == [4] and g[1]["missing"] == [1]
    assert g[0]["psi0_deg"] == pytest.approx(51.0)
    assert g[0]["psi0_deg_seed_sd"] == pytest.approx(1.0)  # sample sd of 50, 52, 51
    assert g[0]["psi0_deg_err"] == pytest.approx(1.0 / math.sqrt(3))
    assert "psi0_deg" not in g[1]


def test_linear_fit_recovers_a_line_and_its_scatter():
    x = np.array([0.025, 0.05, 0.07, 0.1])
    fit = studies.linear_fit(x, 54.0 - 30.0 * x, np.full(4, 0.1))
    assert fit["a"] == pytest.approx(54.0) and fit["b"] == pytest.approx(-30.0)
    # Gaussian noise of known sd: the intercept's error matches the scatter of repeats
    rng = np.random.default_rng(1)
    a = [studies.linear_fit(x, 54.0 - 30.0 * x + rng.normal(0, 0.2, 4), np.full(4, 0.2))["a"]
         for _ in range(2000)]
    expected = studies.linear_fit(x, 54.0 - 30.0 * x, np.full(4, 0.2))["a_err"]
    assert np.std(a) == pytest.approx(expected, rel=0.05)  # 2000 repeats: ~2 % noise


def test_power_fit_recovers_the_exponent():
    x = np.array([0.025, 0.05, 0.1])
    fit = studies.power_fit(x, 0.3 * x ** 1.5, 0.01 * 0.3 * x ** 1.5)
    assert fit["k"] == pytest.approx(1.5) and fit["A"] == pytest.approx(0.3)


def test_dead_zone_height_of_a_known_profile():
    y = np.array([1.25, 3.75, 6.25, 8.75])
    axis = np.ones((4, 1), bool)
    # a stagnation flow, speed 0.02 per d: 0.1 U0 at y = 5 d, 0.25 D_tar for D_tar = 20
    assert dead_zone_height((0.02 * y)[:, None], axis, y, 20.0) == pytest.approx(0.25)
    # a dead zone: at rest up to 3.75 d, then 0.2 U0 at 6.25: 0.1 U0 at 5 d
    speed = np.array([0.0, 0.0, 0.2, 0.4])[:, None]
    assert dead_zone_height(speed, axis, y, 20.0) == pytest.approx(0.25)
    assert math.isnan(dead_zone_height(np.zeros((4, 1)), axis, y, 20.0))


# -- a real sweep -----------------------------------------------------------------------

def _wait_for(predicate, proc, timeout=300):
    t0 = time.time()
    while not predicate():
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.2)


def test_sweep_killed_resumes_and_reports_a_failed_point(tmp_path):
    (tmp_path / "tiny.toml").write_text(TINY)
    out = tmp_path / "S"
    cmd = [sys.executable, "-m", "granjet.cli", "sweep", "tiny.toml", "--set",
           "grains.friction=0.2,0.5", "--jobs", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    first = out / "grains.friction=0.2" / "seed-7"
    _wait_for(lambda: (first / "checkpoints" / "state.json").exists(), proc)
    proc.send_signal(signal.SIGTERM)  # a scheduler's kill: the points checkpoint and stop
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    assert json.loads((first / "run.json").read_text())["status"] != "complete"
    assert not (out / "sweep.csv").exists()

    done = _granjet(*cmd[3:], cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [(r["grains.friction"], r["status"]) for r in rows] == [("0.2", "done"),
                                                                     ("0.5", "done")]
    table = json.loads((out / "sweep.json").read_text())
    for r in table["rows"]:
        # the resumed run is one run: steps strictly increase through the kill
        led = np.genfromtxt(f"{r['run_dir']}/ledger.csv", delimiter=",", names=True)
        assert np.all(np.diff(led["step"]) > 0)
        for key in ("psi0_deg", "psi0_err_deg", "exit_speed", "temperature_warm",
                    "euler_speed_rms", "euler_pressure_rms", "engine_seconds", "atom_steps"):
            assert math.isfinite(r[key]), key
        # a jet at D_tar/D_grain = 10 sheds its ejecta between 35 and 65 deg from the
        # axis (Euler: 54; measured here 50-53, block errors ~4 deg)
        assert 35 < r["psi0_deg"] < 65
    assert table["base_config"]["seed"] == 7
    assert "versions" in table and table["keys"] == ["grains.friction"]
    # a point's log is a batch log: plain progress lines, not a redrawn bar
    log = (out / "grains.friction=0.2" / "seed-7.log").read_text()
    assert "\r" not in log and len(log.splitlines()) < 200
    # the killed points were resumed from their checkpoints, not started again
    assert "point grains.friction=0.2 seed 7: resuming" in done.stderr

    # figures from the table
    path, numbers = studies.parameter(table, "grains.friction", tmp_path / "f.png",
                                      "friction")
    assert path.stat().st_size > 10_000 and len(numbers["psi0_deg"]["values"]) == 2

    # a point whose run directory is broken fails; the others stand, and it is named
    bad = out / "grains.friction=0.3" / "seed-7"
    bad.mkdir(parents=True)
    base = config.load(tmp_path / "tiny.toml")
    (bad / "config.toml").write_text(base.replace(**{"grains.friction": 0.3}).to_toml())
    (bad / "run.json").write_text("{ not json")
    again = _granjet("sweep", "tiny.toml", "--set", "grains.friction=0.2,0.3", "--out", out,
                     cwd=tmp_path)
    assert again.returncode != 0
    assert "point grains.friction=0.3 seed 7" in again.stderr
    assert "seed-7.log" in again.stderr and "Traceback" not in again.stderr
    rows = {r["grains.friction"]: r for r in csv.DictReader((out / "sweep.csv").open())}
    assert rows["0.2"]["status"] == "done" and rows["0.3"]["status"] == "failed"
    assert rows["0.3"]["log"].endswith("seed-7.log")


def test_sweep_plan_runs_nothing(tmp_path):
    proc = _granjet("sweep", "--set", "jet.width=10,40", "--seeds", "2", "--plan", "--out",
                    tmp_path / "S")
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("jet.width=")]
    assert len(lines) == 4
    # cost grows as D_jet^3: the 40 d points are ~64x the 10 d ones (grains ~ D^2, steps ~ D)
    cost = [float(ln.split()[4]) for ln in lines]
    assert 50 < cost[2] / cost[0] < 80
    assert not (tmp_path / "S").exists()


def test_paper_command_makes_every_figure_and_the_index(tmp_path, monkeypatch):
    from granjet.studies import paper

    tiny = {"about": "test: D_jet = 10-12 d, 2 D_tar/U0",
            "base": {"seed": 7, "time.transient": 1.0, "time.average": 1.0,
                     "output.checkpoint_interval": 0.5, "analysis.blocks": 2},
            "studies": (
                paper.Study("grain_size", (({"jet.width": [10.0, 12.0]}, (7,)),),
                            "jet.width"),
                paper.Study("stick", (({"jet.width": [10.0],
                                        "target.kind": ["slip", "stick"]}, (7,)),),
                            "target.kind"))}
    monkeypatch.setitem(paper.SCALES, "tiny", tiny)
    out = tmp_path / "P"
    result = paper.make_paper("tiny", out, jobs=2, progress=lambda m: None)
    assert result["points"] == result["points_done"] == 3  # slip 10 d is in both studies
    for fig in ("1b", "1c", "2a", "2b", "3a", "3b", "4a", "4b"):
        assert (out / result["figures"][fig]).stat().st_size > 10_000, fig
    page = (out / "index.html").read_text()
    for fig, _, _claim, number in paper.FIGURES:
        assert f"<b>{fig}</b>" in page and number in page
    assert "not made" not in page  # every figure was made; Psi0 is a number, not missing
    text = paper.measured(result)
    assert "D_jet = 12 d" in text["Psi0"] and "Euler 54.24" in text["Psi0"]
    assert "stick target" in text["1b"]
    # the stick target holds a dead zone taller than the slip target's stagnation region
    runs = result["numbers"]["runs"]
    assert runs["stick"]["dead_zone_height"] > runs["slip"]["dead_zone_height"]
    for study in ("grain_size", "stick"):
        rows = list(csv.DictReader((out / study / "sweep.csv").open()))
        assert rows and all(r["status"] == "done" for r in rows)
    # again: nothing left to run, the page is rebuilt, the wall time accumulates
    again = paper.make_paper("tiny", out, jobs=2, progress=lambda m: None)
    assert again["invocations"] == 2 and again["engine_seconds"] == result["engine_seconds"]


def test_paper_scale_writes_a_cluster_job(tmp_path):
    proc = _granjet("paper", "--scale", "paper", "--out", tmp_path / "job")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads((tmp_path / "job" / "plan.json").read_text())
    assert plan["config"]["jet"]["width"] == 200.0
    # ~3e5 grains for 2.5e7 steps: the estimate's geometry (plan.py), 5x the 1.5e12 once
    # quoted in paper.toml
    assert 3e12 < plan["atom_steps"] < 2e13 and plan["predicted_seconds"] > 0
    script = (tmp_path / "job" / "job.sh").read_text()
    assert "granjet run --resume run" in script and "#SBATCH --ntasks=256" in script
    # the packing (hours on one core) is a one-task job of its own, before the run's
    pack = (tmp_path / "job" / "pack.sh").read_text()
    assert "#SBATCH --ntasks=1" in pack and "--prepare-only" in pack
    assert plan["packing_seconds"] > 3600
    hours = int(re.search(r"#SBATCH --time=(\d+):00:00", pack).group(1))
    assert hours * 3600 >= 1.5 * plan["packing_seconds"]
    assert "--dependency=afterok" in (tmp_path / "job" / "submit.sh").read_text()
    assert not (tmp_path / "job" / "run").exists()


def test_prepare_only_makes_the_run_directory_and_runs_nothing(tmp_path):
    # (its resume, on the real Slurm: tests/test_slurm.py, the paper job's test)
    out = tmp_path / "tiny"
    proc = _granjet("run", "small", "--out", out, "--prepare-only", "--np", "2")
    assert proc.returncode == 2 and "--prepare-only" in proc.stderr and "--np" in proc.stderr
    assert not out.exists() and "Traceback" not in proc.stderr
    proc = _granjet("run", "small", "--out", out, "--prepare-only")
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "prepared" and (out / "tile.0.data").exists()
    assert not (out / "ledger.csv").exists() and not (out / "summary.json").exists()
    assert "granjet run --resume" in proc.stderr


def test_plan_predicts_the_small_jets_cost(small_run):
    """The geometric estimate (plan.py, calibrated at D_jet = 20 and 40 d on the default
    geometry) against a jet it was not calibrated on: the small example, D_jet = 12 d."""
    from granjet.config import plan

    run_dir, summary = small_run
    est = plan.estimate(config.load(run_dir / "config.toml"))
    sim = summary["simulation"]
    assert est["steps"] == pytest.approx(sim["steps"], rel=1e-3)
    # the estimate counts steady grains over the whole run; the start-up holds fewer, and
    # the calibration's residual was 5 %: within 15 %
    assert est["atom_steps"] == pytest.approx(sim["atom_steps"], rel=0.15)
    assert est["grains"] == pytest.approx(sim["grains_steady_mean"], rel=0.15)
    proc = _granjet("plan", run_dir / "config.toml", "--json", "--np", "2",
                    "--throughput", "1e7")
    numbers = json.loads(proc.stdout)
    # on 2 ranks: the serial time over the scaling model's speed-up (granjet.config.scaling)
    assert numbers["perfect_seconds"] == pytest.approx(numbers["atom_steps"] / 2e7)
    assert numbers["predicted_seconds"] == pytest.approx(
        numbers["atom_steps"] / (1e7 * numbers["speedup"]))
    assert 1 < numbers["speedup"] <= 2


def test_a_run_that_only_checkpoints_differently_is_the_same_point():
    # a long run made apart (inputs/examples/d56.toml checkpoints every 0.5 D_tar/U0)
    # is the grain-size point of `granjet paper --scale full` (the default's 2.0)
    from granjet.studies.sweep import same_run

    base = config.load()
    point = Point((("jet.width", 56.0),), 1).config(base)
    made = config.load("d56")
    assert same_run(made, point) and made != point
    assert not same_run(made.replace(**{"grains.friction": 0.3}), point)


def test_predictions_use_what_this_machine_measured(tmp_path, monkeypatch):
    from granjet.config import plan as plan_mod

    monkeypatch.setenv("GRANJET_CACHE", str(tmp_path))
    default, source = plan_mod.throughput()
    assert default == plan_mod.THROUGHPUT and "no lammps run" in source
    plan_mod.record_throughput(9.0e6, 300.0, 1, "lammps")
    plan_mod.record_throughput(11.0e6, 300.0, 1, "lammps")
    plan_mod.record_throughput(2.0e6, 5.0, 1, "lammps")     # too short to count
    plan_mod.record_throughput(30.0e6, 300.0, 2, "lammps")  # two ranks: not per rank
    rate, source = plan_mod.throughput()
    assert rate == 10.0e6 and "last 2 serial lammps" in source
    assert plan_mod.throughput("liggghts")[0] == plan_mod.THROUGHPUT
    # the newest KEEP_RUNS of each engine are kept: a round jet's rate stays through a
    # longer stream of planar runs
    plan_mod.record_throughput(5.0e6, 300.0, 1, "lammps-3d")
    for _ in range(plan_mod.KEEP_RUNS + 1):
        plan_mod.record_throughput(10.0e6, 300.0, 1, "lammps")
    assert plan_mod.throughput("lammps-3d")[0] == 5.0e6
    assert f"last {plan_mod.KEEP_RUNS} serial lammps" in plan_mod.throughput()[1]
    # the packing's own cost grows with its disks: the default's is about a minute
    before, source = plan_mod.packing_estimate(config.load())
    assert 30 < before < 120 and "development machine" in source
    # once this machine has made packings and timed their CPU, they set the prefactor:
    # two that took 4x the development machine's law; not counted, an older file with
    # only its wall time (which counts the other jobs on the cores), one too small, a
    # loose packing and one of another polydispersity
    law = plan_mod.PACKING_SECONDS / plan_mod.PACKING_GRAINS ** plan_mod.PACKING_POWER
    (tmp_path / "packings").mkdir()
    for name, n, cpu in (("a", 3400, 4 * law * 3400 ** plan_mod.PACKING_POWER),
                         ("b", 13500, 4 * law * 13500 ** plan_mod.PACKING_POWER),
                         ("c", 6000, None), ("d", 100, 1e4), ("e", 5000, "loose"),
                         ("f", 5000, "a=0.1")):
        meta = {"wall_time": 1e5, "target_packing_fraction": 0.8 if cpu == "loose" else None,
                **({"cpu_time": 1e4 if isinstance(cpu, str) else cpu} if cpu else {})}
        np.savez(tmp_path / "packings" / f"packing_{name}.npz", diameter=np.ones(n),
                 meta=json.dumps(meta), polydispersity=0.1 if cpu == "a=0.1" else 0.2)
    after, source = plan_mod.packing_estimate(config.load())
    assert after == pytest.approx(4 * before, rel=1e-9)
    assert "calibrated on this machine's 2 cached packing(s)" in source


def test_a_point_whose_balance_does_not_close_is_flagged():
    from granjet.studies.sweep import balance_closes

    assert balance_closes(0.018, 0.025) and balance_closes(-0.004, 0.012)
    assert not balance_closes(0.126, 0.004) and balance_closes(float("nan"), float("nan"))
    rows = [{"k": 1, "seed": s, "status": "done", "psi0_deg": 50.0, "psi0_err_deg": 0.1,
             "balance_closes": s != 2, "target_width": 10.0, "grain_to_target": 0.1,
             "psi0_euler_deg": 54.24} for s in (1, 2)]
    (g,) = average(rows, ["k"])
    assert g["balance_closes"] is False and g["psi0_deg"] == 50.0


def test_a_study_runs_alone_and_every_first_seed_runs_first(tmp_path):
    from granjet.studies import paper

    points = paper.all_points("full", ["rigidity"])
    # the rigidity study at 20 d: four max_overlap values (the default's among them), 3 seeds
    assert len(points) == 12 and {p.seed for p in points} == {1, 2, 3}
    assert all(p.config(paper.base_config("full")).jet.width == 20.0 for p in points)
    order = run_order(paper.base_config("full"), points)
    assert [p.seed for p in order] == [1] * 4 + [2] * 4 + [3] * 4
    # within a seed the stiffest grains (the smallest overlap: the shortest step) go first
    first = [p.config(paper.base_config("full")).grains.max_overlap for p in order[:4]]
    assert first == sorted(first)
    proc = _granjet("paper", "--scale", "full", "--study", "rigidty", "--out", tmp_path / "P")
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert "--study = 'rigidty'" in proc.stderr and "rigidity" in proc.stderr
    for args in (("paper", "--analyse-shared"), ("paper", "--analyse-shared", "--submit",
                                                  "slurm")):  # only with --no-run
        proc = _granjet(*args, "--out", tmp_path / "P")
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert "--analyse-shared: goes with --no-run" in proc.stderr
    assert not (tmp_path / "P").exists()


def test_a_bin_size_point_is_analysed_from_its_trajectorys_run(tmp_path, monkeypatch):
    """A point that changes only the analysis (a bin-size study) is not simulated again:
    its dumps are the default point's (hard links), its fields are binned its own way,
    and its files say its own config. Under --submit slurm it gets no array task: the
    table job, run as its script says once the array has ended, analyses it. sbatch is
    replaced by a recorder here (the real one-node Slurm runs arrays in test_slurm.py);
    the array's one task is run here as the task would."""
    import shlex

    import h5py

    from granjet import config as config_mod
    from granjet.config.slurm import SlurmOptions
    from granjet.studies import slurm
    from granjet.studies.sweep import run_points

    submitted = []
    monkeypatch.setattr(slurm, "check_sbatch", lambda: None)
    monkeypatch.setattr(slurm, "_sbatch", lambda script, *o: submitted.append(script) or
                        str(len(submitted)))
    (tmp_path / "tiny.toml").write_text(TINY)
    base = config_mod.load(tmp_path / "tiny.toml")
    points = [p.canonical(base) for p in grid({"analysis.bin_size": [2.5, 5.0]}, (7,))]
    out = (tmp_path / "S").resolve()
    table_args = ["sweep", str(tmp_path / "tiny.toml"), "--set=analysis.bin_size=2.5,5",
                  "--seeds=1", f"--out={out}", "--no-run"]
    record = slurm.submit(base, points, out, table_args, SlurmOptions(), what="test")
    coarse = next(p for p in points if p.values).run_dir(out)
    fine = next(p for p in points if not p.values).run_dir(out)
    tasks = {e["run_dir"]: e for e in record["points"]}
    assert tasks[str(coarse)]["task"] is None and tasks[str(fine)]["task"] == 0
    assert tasks[str(coarse)]["trajectory_of"] == str(fine)
    array = (out / "slurm" / "points.sh").read_text()
    assert str(fine) in array and str(coarse) not in array
    monkeypatch.setattr(slurm, "queue", lambda jobs: None)   # squeue not reachable
    states = {r["run_dir"]: r for r in slurm.point_states(out)["points"]}
    assert states[str(coarse)]["state"] == "shared"          # not "todo": no task to wait for
    assert states[str(coarse)]["job"] == record["table_job"]
    assert states[str(fine)]["state"] == "todo"

    assert run_points(base, [next(p for p in points if not p.values)], out,
                      progress=lambda m: None) == []
    line = (out / "slurm" / "table.sh").read_text().strip().splitlines()[-1]
    assert line.endswith("--no-run --analyse-shared --jobs=1")
    proc = subprocess.run(shlex.split(line), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert [r["status"] for r in json.loads((out / "sweep.json").read_text())["rows"]] == \
        ["done", "done"]
    assert {r["state"] for r in slurm.point_states(out)["points"]} == {"done"}

    frame = sorted((fine / "dumps").iterdir())[-1]
    assert (coarse / "dumps" / frame.name).stat().st_ino == frame.stat().st_ino
    assert "engine:" not in (coarse.parent / "seed-7.log").read_text()  # no engine ran
    summary = json.loads((coarse / "summary.json").read_text())
    assert summary["config"]["analysis"]["bin_size"] == 5.0
    assert summary["trajectory_of"] == str(fine)
    meta = json.loads((coarse / "run.json").read_text())
    assert meta["provenance"]["config"]["analysis"]["bin_size"] == 5.0
    with h5py.File(coarse / "fields.h5") as f, h5py.File(fine / "fields.h5") as g:
        ny = [h["y"].size for h in (f, g)]
    assert abs(ny[1] / ny[0] - 2) < 0.2  # bins twice as tall


def test_a_point_finished_meanwhile_by_another_process_is_not_run_again(tmp_path,
                                                                       monkeypatch):
    """A sweep decides what to run when it starts; a point analysed meanwhile by another
    process is skipped, not started (``granjet run`` would refuse its complete directory
    and the sweep would call it failed). The stand-in for the first point's run writes
    the second point's summary, as a `granjet run` of its config elsewhere would."""
    import shlex

    from granjet import config as config_mod
    from granjet.studies import sweep

    (tmp_path / "tiny.toml").write_text(TINY)
    base = config_mod.load(tmp_path / "tiny.toml")
    first, second = [p.canonical(base) for p in grid({"analysis.bin_size": [2.5, 5.0]}, (7,))]
    out = (tmp_path / "S").resolve()
    other = shlex.quote(str(second.run_dir(out)))
    monkeypatch.setattr(sweep, "GRANJET", [
        "sh", "-c", f"mkdir -p {other} && echo '{{\"analysis\": {{}}}}' > {other}/summary.json",
        "granjet"])
    said = []
    failed = sweep._run_queue(base, [first, second], out, 1, said.append, "point", False)
    assert failed == [], said
    assert said[1] == f"point {first.slug} seed 7: starting", said
    assert said[-1] == f"point {second.slug} seed 7: done meanwhile, not run", said
    assert sweep.status(second, out) == "done"


def test_the_axisymmetric_study_is_a_round_jet_at_three_ratios_within_the_quick_budget():
    from granjet.config import plan
    from granjet.studies import paper

    for scale, width in (("quick", 6.0), ("full", 20.0)):
        base = paper.base_config(scale)
        points = paper.study_points(paper._study(scale, "axisymmetric"), base)
        cfgs = [p.config(base) for p in points]
        assert all(c.jet.geometry == "axisymmetric" and c.jet.width == width for c in cfgs)
        assert sorted(c.target.width_ratio for c in cfgs) == [0.5, 1.0, 2.0]
    # the quick scale's budget is minutes per run: the three round jets predicted (at the
    # round jet's measured 11 M atom-steps per CPU s, docs/round-jet.md) under 10 min
    # (estimated 1.6e9 atom-steps: 2.4 min)
    quick = paper.base_config("quick")
    seconds = sum(plan.estimate(p.config(quick))["atom_steps"] / 1.1e7
                  for p in paper.study_points(paper._study("quick", "axisymmetric"), quick))
    assert seconds < 600


def test_the_full_round_jet_at_one_ratio_is_the_shipped_default3d_run():
    """So one run of hours serves `granjet run default3d` and the full study (moved into
    its pool), and the three ratios share default3d's packing (same jet, same seed)."""
    from granjet.config.shipped import example_path
    from granjet.studies import paper
    from granjet.studies.sweep import same_run

    d3 = config.load(str(example_path("default3d")))
    base = paper.base_config("full")
    cfgs = [p.config(base) for p in paper.study_points(paper._study("full", "axisymmetric"),
                                                        base)]
    assert [same_run(c, d3) for c in cfgs].count(True) == 1
    assert all(c.seed == d3.seed and c.jet == d3.jet for c in cfgs)


def test_the_round_jets_planar_twin_is_the_full_scales_20d_default_at_its_seeds():
    """The full study's round jet (D_jet = 20 d) is set beside the planar base run at 20 d,
    seeds 1-3 (the grain-size and knob studies' default point); the quick scale runs no
    planar jet of the round one's 6 d, so it has none."""
    from pathlib import Path

    from granjet.studies import paper

    full = paper.base_config("full")
    twins = paper.twin_points("full", full)
    assert [p.run_dir(Path("P")) for p in twins] == [Path(f"P/seed-{s}") for s in (1, 2, 3)]
    assert all(p.config(full).jet.geometry == "planar" and p.config(full).jet.width == 20.0
               for p in twins)
    assert paper.twin_points("quick", paper.base_config("quick")) == []


def test_a_single_seed_point_keeps_its_runs_lower_bound_flag():
    def rows(seeds, flag):
        return [{"k": 1, "seed": s, "status": "done", "psi0_deg": 50.0, "psi0_err_deg": 0.1,
                 "balance_closes": True, "psi0_err_lower_bound": flag, "target_width": 10.0,
                 "grain_to_target": 0.1, "psi0_euler_deg": 54.24} for s in seeds]

    # one seed: its run's error is all the point has, and the run said it is a lower bound
    (g,) = average(rows([1], True), ["k"])
    assert g["psi0_err_lower_bound"] is True
    (g,) = average(rows([1], False), ["k"])
    assert g["psi0_err_lower_bound"] is False
    # two seeds: their scatter is in the error (max(seed sd, block) / sqrt(n))
    (g,) = average(rows([1, 2], True), ["k"])
    assert g["psi0_err_lower_bound"] is False
