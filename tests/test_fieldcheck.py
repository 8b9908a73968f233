"""The convergence study's field test (granjet.studies.fieldcheck): a knob that leaves the
signed divergence and curl fields alone is converged in them even when a median of their
absolute values moves, and one that shifts a field is not. Synthetic fields.h5 files,
with bin noise larger than the block errors they quote (as the runs' slow fluctuations
make it: docs/results.md), so the test leans on its seed-pair yardstick, not on the
block errors being right."""

from __future__ import annotations

import numpy as np
import pytest

from granjet.fields.coarse import bin_errors
from granjet.fields.h5io import write_fields
from granjet.studies import fieldcheck
from granjet.studies import figures as studies

KEY = "grains.steps_per_collision"
VALUES = (12.5, 25.0, 50.0)
ERR = 0.05      # each bin's quoted block error (U0/D_tar)
SLOW = 1.3      # the true noise over the quoted error (the runs' seed pairs: ~1.1-1.3)


def _runs(tmp_path, shift: float, seed: int = 0, other_bins: bool = False) -> list[dict]:
    """Three seeds per knob value; at 12.5 the curl field is shifted by ``shift`` in every
    near bin (``other_bins``: and its bins are three times as wide). Rows as a sweep table
    holds them."""
    rng = np.random.default_rng(seed)
    rows = []
    for v in VALUES:
        h = 3.0 if other_bins and v == 12.5 else 1.0   # 1:3 bins share some centres
        x, y = h * (np.arange(10) + 0.5), h * (np.arange(12) + 0.5)
        X, Y = np.meshgrid(x, y)
        truth = np.sin(X / 3) * np.cos(Y / 4)
        near = (X < 8) & (Y < 9)
        for s in (1, 2, 3):
            d = tmp_path / f"{v:g}" / f"seed-{s}"
            d.mkdir(parents=True)
            fields = {"near_region": near}
            for name in ("divergence", "curl"):
                fields[name] = (truth + (shift if v == 12.5 and name == "curl" else 0.0)
                                + rng.normal(0.0, SLOW * ERR, truth.shape))
                fields[f"{name}_err"] = np.full(truth.shape, ERR)
            write_fields(d / "fields.h5", x, y, fields)
            rows.append({KEY: v, "seed": s, "run_dir": str(d), "status": "done"})
    return rows


def _table(rows, median_moves: bool) -> dict:
    """Averaged points whose every headline number is unchanged, but for the vorticity
    median, which (with ``median_moves``) rises by 5 of its errors at 12.5."""
    pts = []
    for v in VALUES:
        p = {KEY: v, "jet.width": 20.0, "seeds": [1, 2, 3]}
        for name, _ in studies.CONVERGENCE_NUMBERS:
            p[name], p[name + "_err"] = 1.0, 0.01
        if median_moves and v == 12.5:
            p["vorticity_median"] += 0.05 * 2 ** 0.5
        pts.append(p)
    return {"versions": {}, "points": pts, "rows": rows}


def test_bin_errors_are_the_standard_error_of_equal_blocks():
    rng = np.random.default_rng(3)
    blocks = [{"curl": rng.normal(size=(4, 5))} for _ in range(4)]
    mean = {"curl": np.mean([b["curl"] for b in blocks], axis=0)}
    err = bin_errors(blocks, [10, 10, 10, 10], mean, ["curl"])["curl"]
    want = np.std([b["curl"] for b in blocks], axis=0, ddof=1) / 2.0
    assert np.allclose(err, want)


def test_a_median_that_moves_over_an_unchanged_field_is_not_counted(tmp_path):
    rows = _runs(tmp_path, shift=0.0)
    _, numbers = studies.convergence(_table(rows, median_moves=True), KEY,
                                     tmp_path / "k.png", "steps per collision", 25.0)
    # the median's move is resolved in the table...
    assert numbers["changes"]["vorticity_median"][0]["resolved"]
    # ...but the signed curl field agrees with the default's within the seeds' yardstick
    curl = numbers["fields"]["curl"]
    assert len(curl["seed_pairs"]) == 9 and not any(r["resolved"] for r in curl["changes"])
    # chi2/dof of noise SLOW times the quoted error: SLOW^2, within the yardstick's scatter
    assert curl["yardstick"] == pytest.approx(SLOW ** 2, rel=0.25)
    assert numbers["converged"]
    text = studies.convergence_sentence("time_step", KEY, "steps per collision", numbers)
    assert "curl field against the default's: chi2/dof" in text and "unchanged" in text
    assert "but a median whose field does not move" in text
    assert "vorticity_median at grains.steps_per_collision = 12.5 is not in the signed " \
        "field" in text


def test_a_shifted_field_is_not_converged_whatever_its_median_does(tmp_path):
    # a shift of 2 quoted errors in every bin: chi2/dof rises by ~(2 / sqrt(2/3))^2 = 6
    rows = _runs(tmp_path, shift=2 * ERR)
    for moves in (True, False):
        _, numbers = studies.convergence(_table(rows, median_moves=moves), KEY,
                                         tmp_path / f"k{moves}.png", "steps per collision",
                                         25.0)
        at = {r[KEY]: r for r in numbers["fields"]["curl"]["changes"]}
        assert at[12.5]["resolved"] and not at[50.0]["resolved"]
        assert not any(r["resolved"] for r in numbers["fields"]["divergence"]["changes"])
        # the field's change counts, and so does the median's move beside it
        assert not numbers["converged"]
        assert numbers["field_changes"] == ["the curl field at grains.steps_per_collision = 12.5"]
        assert ("vorticity_median at grains.steps_per_collision = 12.5" in
                numbers["resolved_changes"]) is moves
    numbers["sentence"] = "s"
    table = studies.convergence_table({"time_step": numbers},
                                      {"time_step": (KEY, "steps per collision")})
    row = next(ln for ln in table.splitlines() if ln.startswith("| steps per collision | 12.5"))
    assert row.count("**") == 2     # the curl field's cell, bold


def test_runs_without_stored_fields_leave_the_test_out(tmp_path):
    rows = [{KEY: v, "seed": 1, "run_dir": str(tmp_path / "none"), "status": "done"}
            for v in VALUES]
    assert fieldcheck.field_changes(rows, KEY, 25.0) == ({}, 3)


def test_the_floors_grow_by_the_slow_noise_the_seeds_show(tmp_path):
    """A divergence median 1.7 block floors up is signal by the blocks alone, but the
    seeds' yardstick says the noise is SLOW = 1.3 times what the blocks see: against the
    floor scaled by that it is noise (1.7 / 1.3 = 1.3 < SIGNAL_OVER_FLOOR = 1.5)."""
    table = _table(_runs(tmp_path, shift=0.0), median_moves=False)
    for p in table["points"]:
        p["divergence_median_floor"] = 0.02
        p["divergence_median"] = 1.7 * 0.02
    _, numbers = studies.convergence(table, KEY, tmp_path / "f.png", "steps per collision",
                                     25.0)
    k = numbers["fields"]["divergence"]["yardstick"] ** 0.5
    assert 1.7 / k < studies.SIGNAL_OVER_FLOOR < 1.7
    (verdict,) = [v for v in studies.floor_verdicts(numbers) if v.startswith("divergence")]
    assert f"x{k:.2f}: the slow noise the seeds show): noise" in verdict
    numbers.pop("fields")
    (verdict,) = [v for v in studies.floor_verdicts(numbers) if v.startswith("divergence")]
    assert verdict.endswith(": signal (it stays above its floor)")


def test_a_median_on_other_bins_is_judged_by_itself(tmp_path):
    """The bin-size knob: no bin of the finer grid is one of the default's, so there is no
    field to judge by, and the median's move counts."""
    rows = _runs(tmp_path, shift=0.0, other_bins=True)
    _, numbers = studies.convergence(_table(rows, median_moves=True), KEY,
                                     tmp_path / "b.png", "steps per collision", 25.0)
    assert [r[KEY] for r in numbers["fields"]["curl"]["changes"]] == [50.0]
    assert not numbers["converged"] and not numbers["median_moves"]
    assert numbers["resolved_changes"] == ["vorticity_median at grains.steps_per_collision = 12.5"]


def test_a_coherent_shift_below_the_bins_noise_is_caught_by_its_mean(tmp_path):
    """0.6 of a quoted error in every bin: chi2/dof rises by ~0.3 (0.6^2 / (2/3) / SLOW^2),
    near the seed pairs' scatter, but the weighted mean over 56 bins moves by ~5.5 of its
    errors (~4 once scaled by the slow noise, SLOW), past SHIFT_RESOLVED = 3."""
    rows = _runs(tmp_path, shift=0.6 * ERR)
    _, numbers = studies.convergence(_table(rows, median_moves=False), KEY,
                                     tmp_path / "c.png", "steps per collision", 25.0)
    curl = numbers["fields"]["curl"]
    at = {r[KEY]: r for r in curl["changes"]}
    # chi2 alone would not see it
    assert at[12.5]["chi2_dof"] < curl["yardstick"] + fieldcheck.RESOLVED * curl["yardstick_sd"]
    assert at[12.5]["shift"] == pytest.approx(0.6 * ERR, abs=3 * at[12.5]["shift_err"])
    assert at[12.5]["shift_pull"] > fieldcheck.SHIFT_RESOLVED and at[12.5]["resolved"]
    assert abs(at[50.0]["shift_pull"]) < fieldcheck.SHIFT_RESOLVED
    assert 1.0 <= curl["shift_scale"] < 2.0
    assert not numbers["converged"]


def test_only_finished_runs_enter_and_a_reanalysis_is_not_judged(tmp_path):
    """A failed run's fields (here: shifted far off) are left out; an ``analysis.*`` knob's
    points are the default's trajectory analysed another way, so the field test judges
    none of its values (its median's move then counts) and says why."""
    rows = _runs(tmp_path, shift=0.0)
    bad = _runs(tmp_path / "bad", shift=10 * ERR)
    rows += [dict(r, status="failed", seed=r["seed"] + 3) for r in bad if r[KEY] == 12.5]
    _, numbers = studies.convergence(_table(rows, median_moves=True), KEY, tmp_path / "d.png",
                                     "steps per collision", 25.0)
    assert numbers["converged"] and len(numbers["fields"]["curl"]["seed_pairs"]) == 9
    other = "analysis.blocks"
    table = _table([dict(r, **{other: r[KEY] / 25 * 4}) for r in rows], median_moves=True)
    for p in table["points"]:
        p[other] = p[KEY] / 25 * 4
    _, numbers = studies.convergence(table, other, tmp_path / "b.png", "blocks", 4.0)
    assert all(not f["changes"] for f in numbers["fields"].values())
    assert not numbers["converged"] and not numbers["median_moves"]
    text = studies.convergence_sentence("blocks", other, "blocks", numbers)
    assert "no field test: this knob's points are the default's trajectory" in text
