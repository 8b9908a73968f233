"""The run directory's contract (granjet.rundir): the names on disk and the summary merge."""

import json

import numpy as np
import pytest

from granjet import rundir
from granjet.errors import InputFileError


def test_the_names_are_those_existing_run_directories_hold():
    # renaming any of these would orphan every run directory already on disk
    assert (rundir.CONFIG_FILE, rundir.RUN_FILE, rundir.LEDGER_FILE, rundir.TARGET_FILE,
            rundir.SUMMARY_FILE, rundir.FIELDS_FILE, rundir.DUMPS_DIR,
            rundir.CHECKPOINTS_DIR, rundir.STATE_FILE) == (
        "config.toml", "run.json", "ledger.csv", "target.csv", "summary.json", "fields.h5",
        "dumps", "checkpoints", "state.json")
    assert (rundir.SIMULATION, rundir.ANALYSIS) == ("simulation", "analysis")
    assert rundir.ledger_header() == (
        "step,time,atoms,mass,mass_above,inserted_mass,in_target,wall_overlap,pair_overlap,"
        "target_force,feed_force,wall_seconds,atom_steps")


def test_merge_keeps_what_other_writers_put_there(tmp_path):
    rundir.merge_summary(tmp_path, {rundir.SIMULATION: {"steps": 10}, "seed": 3})
    merged = rundir.merge_summary(tmp_path, {rundir.ANALYSIS: {"psi0_deg": 54.0}})
    assert merged == {"simulation": {"steps": 10}, "seed": 3, "analysis": {"psi0_deg": 54.0}}
    assert rundir.read_summary(tmp_path) == merged
    # a section written again replaces that section only
    rundir.merge_summary(tmp_path, {rundir.SIMULATION: {"steps": 20}})
    assert json.loads((tmp_path / "summary.json").read_text()) == dict(
        merged, simulation={"steps": 20})


def test_no_summary_reads_as_empty_and_a_broken_one_is_named(tmp_path):
    assert rundir.read_summary(tmp_path) == {}
    (tmp_path / "summary.json").write_text("[1, 2]\n")
    with pytest.raises(InputFileError, match="summary file"):
        rundir.merge_summary(tmp_path, {"analysis": {}})
    assert (tmp_path / "summary.json").read_text() == "[1, 2]\n"  # left as it was


def test_ledger_rows_read_back_as_written(tmp_path):
    rows = [(k * 100, 0.1 * k, 50 + k, 1.0 / 3.0, 0.25, 2.0, 0, 0.01, float("nan"), -1.5,
             0.5, 0.2 * k, 5000.0 * k) for k in range(1, 4)]
    text = "\n".join([rundir.ledger_header()] + [rundir.ledger_line(r) for r in rows]) + "\n"
    (tmp_path / "ledger.csv").write_text(text)
    assert rundir.ledger_line(rows[0]).startswith("100,0.1,51,0.3333333333,0.25,2,0,0.01,nan,")
    led = rundir.read_ledger(tmp_path)
    assert tuple(led) == rundir.LEDGER_COLUMNS
    assert np.array_equal(led["step"], [100, 200, 300])
    assert np.isnan(led["pair_overlap"]).all()  # LIGGGHTS's rows without a frame


def test_target_header():
    assert rundir.target_header(3) == "step,strip0,strip1,strip2"


def test_the_run_record_reads_runs_written_before_it_had_a_schema(tmp_path):
    from conftest import write_record
    from granjet.errors import InputFileError

    write_record(tmp_path)
    data = json.loads((tmp_path / "run.json").read_text())
    assert data["schema"] == rundir.SCHEMA == 1
    del data["schema"]  # as every run.json before the typed record (same keys otherwise)
    record = rundir.RunRecord.from_dict(data)
    assert record.schema == 1 and record.to_dict() == {**data, "schema": 1}
    with pytest.raises(InputFileError, match="schema 2"):
        rundir.RunRecord.from_dict({**data, "schema": 2})
    with pytest.raises(InputFileError, match=r"dt = 'fast': must be a float"):
        rundir.RunRecord.from_dict({**data, "dt": "fast"})
    with pytest.raises(InputFileError, match="unknown key"):
        rundir.RunRecord.from_dict({**data, "speed": 1.0})
