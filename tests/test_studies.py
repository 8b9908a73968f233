"""The grain-size extrapolation (granjet.studies.figures.extrapolation_fit) on synthetic data
whose continuum limit is known, and grain_size's numbers and figures from a synthetic
sweep table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granjet.studies import figures as studies

X_INF = 54.24                     # Euler's Psi0 at D_tar = D_jet: the truth of the synthetics
DELTA = 1 / np.array([10, 14, 20, 28, 40, 56, 80.0])   # D_grain/D_tar of the points
MU_S = 0.28                       # a yield friction, the truth of the mu_eff synthetic
SIGMA = 0.05                      # deg, the noise of every point (and its quoted error)
DRAWS = 400


def _curved(rng):
    return X_INF - 30.0 * DELTA ** 0.7 + rng.normal(0.0, SIGMA, DELTA.size)


def test_power_law_without_noise_is_recovered_exactly():
    y = X_INF - 30.0 * DELTA ** 0.7
    f = studies.extrapolation_fit(DELTA, y, np.full(DELTA.size, SIGMA))
    assert f["model"] == "power"
    # exact data: only the minimiser's tolerance (xatol 1e-8 in b) is left
    assert f["params"][2] == pytest.approx(0.7, abs=1e-6)
    assert f["x_inf"] == pytest.approx(X_INF, abs=1e-6)
    assert f["at_eval"] == pytest.approx(X_INF - 30.0 * 200.0 ** -0.7, abs=1e-6)
    assert f["chi2"] < 1e-10 and f["dof"] == 4


def test_curved_synthetic_extrapolates_within_its_quoted_error():
    # Pull (X_inf_fit - truth)/err over DRAWS noise draws: its sd should be about 1.
    # Measured (seeds 1, 2, 20 of this draw): sd 1.04, 1.05, 1.13, 68 % within 1. It is
    # a mixture: in the ~75 % of draws where the power law wins, the pulls have sd 0.6-0.7
    # (the Akaike spread of the quadratic's extrapolation, 0.58 deg lower, is added to
    # their error); in the ~25 % where the quadratic fits the points better, they sit
    # near -2 (the spread covers only part of its bias). The sample sd of DRAWS pulls
    # scatters by about 1/sqrt(2 DRAWS) = 0.035 for normal ones, more for this mixture
    # (0.05 between the three seeds): [0.85, 1.25] is the measured range +- 3 of those.
    rng = np.random.default_rng(20)
    pulls, models, stat = [], [], []
    for _ in range(DRAWS):
        f = studies.extrapolation_fit(DELTA, _curved(rng), np.full(DELTA.size, SIGMA))
        pulls.append((f["x_inf"] - X_INF) / f["x_inf_err"])
        stat.append((f["x_inf"] - X_INF) / f["x_inf_err_stat"])
        models.append(f["model"])
    pulls = np.array(pulls)
    assert 0.85 < pulls.std() < 1.25, pulls.std()
    # the quadratic's wins bias the mean pull to -0.47..-0.57 (measured): less than
    # the error, and far less than the bias without the spread
    assert abs(pulls.mean()) < 0.75, pulls.mean()
    # within 2 errors: 95 % for normal pulls, measured 88 % here (the quadratic's wins)
    assert np.mean(np.abs(pulls) < 2) > 0.85
    # the noise resolves the curvature: the straight line is never chosen (its chi^2
    # is ~40 per dof here), the power law most of the time
    assert "linear" not in models and models.count("power") > DRAWS / 2
    # without the model spread the error understates the scatter badly (measured 3.7):
    # the spread is needed, not decoration
    assert np.std(stat) > 2.0


def test_linear_synthetic_picks_the_linear_model():
    # The linear model is acceptable (p >= 0.05) in 95 % of the draws by construction of
    # the test; over 200 draws the rejected count is 10 +- 3.1 (binomial), so at least
    # 180 linear choices is the expectation minus 3 sd.
    rng = np.random.default_rng(21)
    chosen, pulls = [], []
    for _ in range(200):
        y = X_INF - 30.0 * DELTA + rng.normal(0.0, SIGMA, DELTA.size)
        f = studies.extrapolation_fit(DELTA, y, np.full(DELTA.size, SIGMA))
        chosen.append(f["model"])
        pulls.append((f["x_inf"] - X_INF) / f["x_inf_err"])
    assert chosen.count("linear") >= 180
    # with the spread of the curved models included the error can only be larger than
    # the linear fit's alone: pulls at most as wide as unit normal ones (+3 sd of the sd)
    assert np.std(pulls) < 1.0 + 3 / math.sqrt(400)


def test_linear_choice_matches_linear_fit():
    rng = np.random.default_rng(22)
    y = X_INF - 30.0 * DELTA + rng.normal(0.0, SIGMA, DELTA.size)
    e = np.full(DELTA.size, SIGMA)
    f, lin = studies.extrapolation_fit(DELTA, y, e), studies.linear_fit(DELTA, y, e)
    assert f["model"] == "linear"
    assert f["x_inf"] == pytest.approx(lin["a"], rel=1e-12)
    assert f["x_inf_err_stat"] == pytest.approx(lin["a_err"], rel=1e-9)
    assert f["chi2"] == pytest.approx(lin["chi2"], rel=1e-9)


def test_few_points_fall_back_to_what_can_be_tested():
    e = np.full(3, SIGMA)
    f = studies.extrapolation_fit(DELTA[:3], X_INF - 30 * DELTA[:3] ** 0.7, e)
    # 3 points: only the straight line keeps a degree of freedom to be tested
    assert f["model"] == "linear" and set(f["models"]) == {"linear"}
    f = studies.extrapolation_fit(DELTA[:2], [50.0, 51.0], e[:2])
    assert f["model"] == "linear" and math.isnan(f["chi2"])
    f = studies.extrapolation_fit(DELTA[:1], [50.0], e[:1])
    assert f["model"] is None and math.isnan(f["x_inf"])
    with pytest.raises(ValueError, match="delta must be > 0"):
        studies.extrapolation_fit([0.0, 0.1, 0.2], [1, 2, 3], [0.1] * 3)


def test_grain_size_keeps_old_numbers_and_adds_the_fits(tmp_path):
    rng = np.random.default_rng(23)
    pts = []
    for d in DELTA:
        p = {"seeds": [1, 2], "jet.width": 1 / d, "grain_to_target": d,
             "psi0_euler_deg": X_INF}
        for k, v in (("psi0_deg", X_INF - 30 * d ** 0.7), ("exit_speed", 1 - 2 * d),
                     ("temperature_warm", 0.1 * d), ("temperature_hot", 0.3 * d),
                     ("euler_speed_rms", 0.5 * d ** 0.5), ("euler_pressure_rms", d),
                     # a finite yield friction: mu_eff -> MU_S, the loss -> 0.3
                     ("mu_eff_median", MU_S + 2 * d), ("budget_dissipation", 0.3 + 3 * d),
                     ("inertial_number_median", 2.5 * d), ("axis_departure_height", 2 + 9 * d),
                     ("axis_pressure_excess", 1.5 * d ** 0.8)):
            err = 0.01 * abs(v) + 1e-4
            p[k], p[k + "_err"] = v + rng.normal(0, err), err
        pts.append(p)
    path, numbers = studies.grain_size({"versions": {}, "points": pts}, tmp_path / "gs.png")
    assert path.exists()
    for key in studies.EXTRAPOLATED:
        n = numbers[key]
        assert {"values", "errors", "continuum_fit", "continuum_fit_err",
                "at_200_fit", "at_200_fit_err", "model", "chi2", "fit"} <= set(n)
        fig = tmp_path / f"gs_{key}.png"
        assert n["figure"] == str(fig) and fig.read_bytes()[:4] == b"\x89PNG"
    assert {"continuum", "continuum_err", "linear"} <= set(numbers["psi0_deg"])
    assert "power_law" in numbers["temperature_warm"]
    # Psi0's extrapolation recovers the truth it was made from, within its error
    p = numbers["psi0_deg"]
    assert abs(p["continuum_fit"] - X_INF) < 3 * p["continuum_fit_err"]
    # and the yield friction its limit is made to have (3 sigma: a 0.3 % chance to fail)
    m = numbers["mu_eff_median"]
    assert abs(m["continuum_fit"] - MU_S) < 3 * m["continuum_fit_err"] < 0.05


def _knob_table(psi0_shift: float) -> dict:
    from granjet.studies.figures import CONVERGENCE_NUMBERS

    pts = []
    for v in (12.5, 25.0, 50.0):
        p = {"grains.steps_per_collision": v, "jet.width": 10.0, "seeds": [1, 2, 3]}
        for name, _ in CONVERGENCE_NUMBERS:
            p[name], p[name + "_err"] = 1.0, 0.1
        p["psi0_deg"] = 50.0 + (psi0_shift if v == 12.5 else 0.0)
        pts.append(p)
    return {"versions": {}, "points": pts}


@pytest.mark.parametrize("shift, converged", [(0.2, True), (0.5, False)])
def test_convergence_verdict_follows_the_seed_errors(tmp_path, shift, converged):
    """A change of 0.2 against a change error of 0.14 (two errors of 0.1 in quadrature)
    is within 2 errors: converged; 0.5 is 3.5 errors: not, and the sentence names it."""
    path, numbers = studies.convergence(_knob_table(shift), "grains.steps_per_collision",
                                        tmp_path / "k.png", "steps per collision", 25.0)
    assert path.stat().st_size > 10_000
    assert numbers["converged"] is converged
    change = numbers["changes"]["psi0_deg"][0]
    assert change["change"] == pytest.approx(shift) and change["change_err"] == pytest.approx(
        0.1 * 2 ** 0.5)
    text = studies.convergence_sentence("time_step", "grains.steps_per_collision",
                                        "steps per collision", numbers)
    assert ("not converged" in text) is (not converged)
    if not converged:
        assert "psi0_deg at grains.steps_per_collision = 12.5" in text


@pytest.mark.parametrize("signal, verdict", [(0.0, "noise"), (0.05, "signal")])
def test_window_study_tells_a_median_that_is_noise_from_signal(tmp_path, signal, verdict):
    """The divergence median of a field that is only noise falls with its floor as the
    window grows (floor ~ 1/sqrt(T)); one with a true divergence of 0.05 stays above it."""
    pts = []
    for window in (8.0, 16.0, 30.0):
        floor = 0.02 * (8.0 / window) ** 0.5
        p = {"time.average": window, "jet.width": 20.0, "seeds": [1]}
        for name, _ in studies.CONVERGENCE_NUMBERS:
            p[name], p[name + "_err"] = 1.0, 0.1
        p["divergence_median"] = math.hypot(signal, floor)  # noise adds to the signal
        p["divergence_median_floor"] = floor
        pts.append(p)
    _, numbers = studies.convergence({"versions": {}, "points": pts}, "time.average",
                                     tmp_path / "w.png", "window", 8.0)
    text = studies.convergence_sentence("window", "time.average", "window", numbers)
    assert "divergence median 0.0" in text and f": {verdict}" in text


def test_convergence_table_marks_what_moved(tmp_path):
    _, converged = studies.convergence(_knob_table(0.2), "grains.steps_per_collision",
                                       tmp_path / "a.png", "steps per collision", 25.0)
    _, moved = studies.convergence(_knob_table(0.5), "grains.steps_per_collision",
                                   tmp_path / "b.png", "steps per collision", 25.0)
    for numbers in (converged, moved):
        numbers["sentence"] = "a sentence"
    text = studies.convergence_table(
        {"a": converged, "b": moved},
        {k: ("grains.steps_per_collision", "steps per collision") for k in "ab"})
    lines = text.splitlines()
    assert lines[0].startswith("| knob | value (default) | Psi0 (deg)")
    rows = [ln for ln in lines if ln.startswith("| steps per collision | 12.5 (25)")]
    assert len(rows) == 2 and "+0.2 ± 0.14 |" in rows[0] and "**+0.5 ± 0.14**" in rows[1]
    assert sum(ln == "- a sentence" for ln in lines) == 2


def test_axisymmetric_study_draws_the_round_jet_beside_its_references(tmp_path):
    # Clanet's fit: 49.6 deg at X = 1 (issue 24 quotes it), none beyond its range X <= 1
    assert float(studies.clanet_psi0_deg(1.0)) == pytest.approx(49.61, abs=0.01)
    assert math.isnan(float(studies.clanet_psi0_deg(2.0)))
    pts = []
    for x, psi, ideal in ((0.5, 28.4, 26.0), (1.0, 43.3, 51.8), (2.0, 61.2, 84.9)):
        p = {"seeds": [1], "target.width_ratio": x, "jet.width": 6.0, "psi0_deg": psi,
             "psi0_deg_err": 0.4, "psi0_euler_deg": ideal}
        for name in studies.ROUND_NUMBERS[2:]:
            p[name], p[name + "_err"] = 0.5, 0.01
        p["psi0_region_deg"], p["psi0_region_deg_err"] = psi + 5.0, 0.4
        pts.append(p)
    planar = {"ratio": [0.5, 1.0, 2.0], "psi0_deg": [30.0, 41.0, 60.0],
              "psi0_err_deg": [1.0, 1.0, 1.0]}
    path, numbers = studies.axisymmetric({"versions": {}, "points": pts},
                                         tmp_path / "axi.png", planar)
    assert path.read_bytes()[:4] == b"\x89PNG"
    assert numbers["ratio"] == [0.5, 1.0, 2.0] and numbers["psi0_deg"][1] == 43.3
    assert numbers["deficit_deg"][1] == pytest.approx(51.8 - 43.3)
    assert numbers["psi0_clanet_deg"][0] == pytest.approx(24.2, abs=0.1)
    assert "X = 1: Psi0 43.3" in numbers["sentence"] and "Clanet 49.6" in numbers["sentence"]
    assert numbers["psi0_region_deg"][1] == 48.3 and "(cone rule 48.30 +- 0.40)" in \
        numbers["sentence"]
    assert "planar_twin" not in numbers  # no planar jet of its grain size given
    # without the planar study in the pool the figure is made all the same
    assert studies.axisymmetric({"versions": {}, "points": pts}, tmp_path / "b.png")[0].exists()


def test_the_round_jet_is_set_beside_the_planar_jet_of_its_grain_size(tmp_path):
    pts = [{"seeds": [12347], "target.width_ratio": x, "jet.width": 20.0, "psi0_deg": psi,
            "psi0_deg_err": 0.3, "psi0_euler_deg": 50.0, "exit_speed": 0.8 + x / 100,
            "exit_speed_err": 0.002, "engine_seconds": 1500.0 * x, "atom_steps": 2.2e10 * x}
           for x, psi in ((0.5, 30.0), (1.0, 47.5), (2.0, 65.0))]
    twin = {"seeds": [1, 2, 3], "psi0_deg": 50.73, "psi0_deg_err": 0.15, "exit_speed": 0.742,
            "exit_speed_err": 0.001, "engine_seconds": 213.0, "atom_steps": 3.0e9}
    _, numbers = studies.axisymmetric({"versions": {}, "points": pts}, tmp_path / "a.png",
                                      twin=twin)
    t = numbers["planar_twin"]
    # the D_tar = D_jet point, not the first or the last
    assert t["psi0_deg"] == {"round": 47.5, "round_err": 0.3, "planar": 50.73,
                             "planar_err": 0.15}
    assert t["exit_speed"]["round"] == pytest.approx(0.81) and t["seeds"] == [1, 2, 3]
    assert t["round_seeds"] == [12347] and math.isnan(t["target_force"]["round"])
    assert "(seeds 1, 2, 3): psi0_deg 47.50 +- 0.30 against 50.73 +- 0.15" in t["sentence"]
    assert "engine 25 against 3.5 CPU min a run" in t["sentence"]
    assert t["sentence"] in numbers["sentence"]
    # a twin with no finished run, or a study without its D_tar = D_jet point: no comparison
    assert "planar_twin" not in studies.axisymmetric(
        {"versions": {}, "points": pts}, tmp_path / "b.png", twin={"seeds": []})[1]
    assert "planar_twin" not in studies.axisymmetric(
        {"versions": {}, "points": [pts[0], pts[2]]}, tmp_path / "c.png", twin=twin)[1]
