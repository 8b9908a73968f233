"""The paper's studies as figures made from a sweep table (``sweep.json``).

Each function takes a table (:func:`granjet.studies.sweep.table`'s dict, or a directory holding
``sweep.json``), draws one PNG and returns ``(path, numbers)``: the fitted numbers it
shows, for the index page and the README. They work on any sweep that varies their key.

Fits are weighted least squares (weights 1/err^2 from the points' errors of the mean);
the parameters' errors come from the covariance, scaled up by the reduced chi^2 when the
points scatter more than their errors say (never down), so an error bar here is at least
what the spread of the points around the fit implies.

The grain-size study also extrapolates with curvature allowed
(:func:`extrapolation_fit`: linear, quadratic or ``X_inf + a delta^b``, chosen by chi^2,
the model spread in the error) and draws one more figure per quantity beside its PNG.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.stats import chi2 as chi2_dist

from granjet.analysis import plots
from granjet.analysis.numbers import fmt
from granjet.studies import fieldcheck
from granjet.studies.sweep import ANALYSIS_ONLY
from granjet.files import read_json
from granjet.euler import JetImpact


# In a table's averaged points every number ``k`` has ``k_err``, the error of the mean
# over seeds (sweep.average), which the figures draw and the fits weigh with.


def load(table) -> dict:
    if isinstance(table, (str, Path)):
        return read_json(Path(table) / "sweep.json", "sweep table")
    return table


def linear_fit(x, y, err) -> dict:
    """y = a + b x, weighted; ``a`` is the extrapolation to x -> 0.

    Returns a, a_err, b, b_err, chi2 (reduced; NaN with 2 points), n.
    """
    x, y, err = (np.asarray(v, float) for v in (x, y, err))
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, err = x[ok], y[ok], err[ok]
    n = len(x)
    if n < 2 or np.ptp(x) == 0:
        return {"a": math.nan, "a_err": math.nan, "b": math.nan, "b_err": math.nan,
                "chi2": math.nan, "n": n}
    good = np.isfinite(err) & (err > 0)
    # a point without an error gets the largest error of the others (none: all equal)
    w_err = np.where(good, err, np.max(err[good]) if good.any() else 1.0)
    A = np.vstack([np.ones(n), x]).T
    W = 1.0 / w_err ** 2
    cov = np.linalg.inv(A.T @ (A * W[:, None]))
    a, b = cov @ (A.T @ (W * y))
    resid = y - (a + b * x)
    chi2 = float(np.sum(W * resid ** 2) / (n - 2)) if n > 2 else math.nan
    scale = max(1.0, chi2) if math.isfinite(chi2) else 1.0
    if not good.any():  # no errors at all: the scatter is all there is
        scale = chi2 if math.isfinite(chi2) else math.nan
    return {"a": float(a), "a_err": float(math.sqrt(cov[0, 0] * scale)), "b": float(b),
            "b_err": float(math.sqrt(cov[1, 1] * scale)), "chi2": chi2, "n": n}


def power_fit(x, y, err) -> dict:
    """y = A x^k: a linear fit of log y on log x (errors err/y); k with its error."""
    x, y, err = (np.asarray(v, float) for v in (x, y, err))
    ok = (x > 0) & (y > 0)
    f = linear_fit(np.log(x[ok]), np.log(y[ok]), err[ok] / y[ok])
    return {"k": f["b"], "k_err": f["b_err"], "A": math.exp(f["a"]) if math.isfinite(
        f["a"]) else math.nan, "chi2": f["chi2"], "n": f["n"]}


def _points(table, key):
    """The table's averaged points that have data, sorted by ``key``."""
    pts = [p for p in load(table)["points"] if p.get("seeds")]
    return sorted(pts, key=lambda p: p[key])


def _col(points, name):
    return np.array([p.get(name, math.nan) for p in points], float)


def _prov(table, what):
    t = load(table)
    return plots.provenance_line(what, "per point", t.get("versions", {}))


def _seeds_note(points):
    counts = sorted({len(p["seeds"]) for p in points})
    return "seeds per point: " + ",".join(map(str, counts))


def grain_size(table, path) -> tuple[Path, dict]:
    """Paper Fig. 2b and its continuum limit: T_G (warm, hot) against D_grain/D_tar,
    log-log with power-law fits; Psi0, the exit speed and the error norms against Euler
    against D_grain/D_tar, each with a linear fit extrapolated to D_grain/D_tar -> 0.

    Beside it, one figure per quantity of :data:`EXTRAPOLATED` with a fit that allows
    curvature (:func:`grain_size_fits`); its numbers join each quantity's: ``fit``,
    ``model``, ``chi2``, ``continuum_fit(_err)``, ``at_200_fit(_err)``, ``figure``. The
    linear ``continuum``, ``continuum_err``, ``at_200`` (and T_G's ``power_law``) stay."""
    pts = _points(table, "grain_to_target")
    x = _col(pts, "grain_to_target")
    numbers: dict = {"grain_to_target": x.tolist()}
    fig, axes = plots.figure(2, 2, figsize=(10, 8))
    ax = axes[0, 0]
    xf = np.geomspace(min(x.min(), 1 / 200) if x.size else 1e-3, x.max() * 1.2 if x.size
                      else 1, 50)
    for key, mark, colour, label in (("temperature_warm", "+", "tab:blue", "warm region"),
                                     ("temperature_hot", "x", "tab:red", "target edge")):
        y, e = _col(pts, key), _col(pts, key + "_err")
        ax.errorbar(x, y, yerr=e, fmt=mark, ms=9, color=colour, capsize=3, label=label)
        fit = power_fit(x, y, e)
        numbers[key] = {"values": y.tolist(), "errors": e.tolist(), "power_law": fit,
                        "at_200": fit["A"] * (1 / 200) ** fit["k"]}
        if math.isfinite(fit["k"]):
            ax.plot(xf, fit["A"] * xf ** fit["k"], "--", color=colour, lw=1,
                    label=f"fit ~ (D_grain/D_tar)^({fit['k']:.2f} +- {fit['k_err']:.2f})")
    ax.axvline(1 / 200, color="0.6", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.text(1 / 200, 0.97, " the paper's D_tar/D_grain = 200", fontsize=7, color="0.4",
            rotation=90, va="top", ha="right", transform=ax.get_xaxis_transform())
    ax.set_yscale("log")
    ax.set_xlabel("D_grain / D_tar")
    ax.set_ylabel("T_G / (rho_jet U0^2)")
    ax.set_title("(Fig. 2b) granular temperature")
    ax.legend(fontsize=7)
    panels = ((axes[0, 1], (("psi0_deg", "Psi0 (deg)", "o", "k"),), "ejecta angle",
               "psi0_euler_deg"),
              (axes[1, 0], (("exit_speed", "exit speed / U0", "o", "k"),), "ejecta speed",
               None),
              (axes[1, 1], (("euler_speed_rms", "|u| rms vs Euler (U0)", "o", "tab:blue"),
                            ("euler_pressure_rms", "p rms vs Euler (rho U0^2)", "s",
                             "tab:red")), "difference from Euler", None))
    xl = np.linspace(0, x.max() * 1.1 if x.size else 1, 20)
    for ax, series, title, euler_key in panels:
        for key, label, mark, colour in series:
            y, e = _col(pts, key), _col(pts, key + "_err")
            fit = linear_fit(x, y, e)
            numbers[key] = {"values": y.tolist(), "errors": e.tolist(), "linear": fit,
                            "continuum": fit["a"], "continuum_err": fit["a_err"],
                            "at_200": fit["a"] + fit["b"] / 200}
            ax.errorbar(x, y, yerr=e, fmt=mark, color=colour, capsize=3, label=label)
            if math.isfinite(fit["a"]):
                ax.plot(xl, fit["a"] + fit["b"] * xl, "--", color=colour, lw=1,
                        label=f"linear fit: {fit['a']:.3g} +- {fit['a_err']:.2g} at 0")
                ax.errorbar([0], [fit["a"]], yerr=[fit["a_err"]], fmt="*", ms=10,
                            color=colour, capsize=3)
        if euler_key and pts:
            ax.axhline(pts[0][euler_key], color="0.3", lw=1, ls="-",
                       label=f"Euler {pts[0][euler_key]:.2f}")
        ax.set_xlim(left=-0.002)
        ax.set_xlabel("D_grain / D_tar")
        ax.set_title(title)
        ax.legend(fontsize=7)
    fig.suptitle(f"grain size (D_tar = D_jet); {_seeds_note(pts)}", fontsize=9)
    for key, fit in grain_size_fits(table, path).items():
        numbers.setdefault(key, {}).update(fit)
    return plots.save(fig, path, _prov(table, "grain-size sweep")), numbers


def target_width(table, path) -> tuple[Path, dict]:
    """Psi0 against D_tar/D_jet over the exact Euler curve."""
    pts = _points(table, "target.width_ratio")
    r = _col(pts, "target.width_ratio")
    y, e = _col(pts, "psi0_deg"), _col(pts, "psi0_deg_err")
    euler = [math.degrees(JetImpact(v).ejecta_angle) for v in r]
    fig, ax = plots.figure(figsize=(6, 4.5))
    rr = np.geomspace(0.25, 4, 80)
    ax.plot(rr, [math.degrees(JetImpact(v).ejecta_angle) for v in rr], "-", color="k",
            lw=1, label="Euler (exact)")
    widths = sorted({p["jet.width"] for p in pts}) if pts and "jet.width" in pts[0] else []
    ax.errorbar(r, y, yerr=e, fmt="o", capsize=3, color="tab:blue",
                label="DEM" + (f", D_jet = {', '.join(f'{w:g}' for w in widths)} d"
                               if widths else ""))
    ax.set_xscale("log")
    ax.set_xlabel("D_tar / D_jet")
    ax.set_ylabel("Psi0 (deg from the jet axis)")
    ax.set_title(f"ejecta angle against target width; {_seeds_note(pts)}")
    ax.legend(fontsize=8)
    numbers = {"ratio": r.tolist(), "psi0_deg": y.tolist(), "psi0_err_deg": e.tolist(),
               "psi0_euler_deg": euler, "deficit_deg": (np.array(euler) - y).tolist()}
    return plots.save(fig, path, _prov(table, "target-width sweep")), numbers


#: Clanet's water bells (J. Fluid Mech. 2001), large Weber number, X = D_tar/D_jet <= 1
CLANET_COEFFICIENT = 0.352


def clanet_psi0_deg(x):
    """Clanet's fit cos Psi0 = 1 - 0.352 X^2 (deg), NaN for X > 1 (outside the fit)."""
    x = np.asarray(x, float)
    with np.errstate(invalid="ignore"):
        return np.where(x <= 1, np.degrees(np.arccos(1 - CLANET_COEFFICIENT * x ** 2)), np.nan)


#: the round jet's numbers the axisymmetric study reports per point (with their errors)
ROUND_NUMBERS = ("psi0_deg", "psi0_region_deg", "exit_speed", "target_force", "momentum_closure",
                 "feed_load_fraction", "temperature_warm", "dead_zone_height",
                 "euler_speed_rms", "euler_pressure_rms")


#: what the round jet is set beside the planar jet of its grain size with (and the cost)
TWIN_NUMBERS = ("psi0_deg", "exit_speed", "target_force", "momentum_closure",
                "feed_load_fraction", "temperature_warm", "engine_seconds", "atom_steps")


def axisymmetric(table, path, planar=None, twin=None) -> tuple[Path, dict]:
    """The round jet (issue 24): Psi0 against D_tar/D_jet for the 3D DEM, the axisymmetric
    ideal fluid (each point's own solve, granjet.euler.axisymmetric), Clanet's water-bell
    fit and, from ``planar`` (the target_width study's numbers, if the pool has them), the
    planar DEM beside the exact planar Euler curve. ``twin``: the planar jet of the round
    jet's D_jet at D_tar = D_jet, seeds averaged (a row of :func:`sweep.average`); the
    numbers then hold ``planar_twin``, the round jet's D_tar = D_jet point beside it."""
    pts = _points(table, "target.width_ratio")
    r = _col(pts, "target.width_ratio")
    y, e = _col(pts, "psi0_deg"), _col(pts, "psi0_deg_err")
    ideal = _col(pts, "psi0_euler_deg")
    fig, ax = plots.figure(figsize=(6.5, 4.8))
    rr = np.geomspace(0.25, 4, 80)
    ax.plot(rr, [math.degrees(JetImpact(v).ejecta_angle) for v in rr], "-", color="0.6",
            lw=1, label="planar Euler (exact)")
    if planar and planar.get("ratio"):
        ax.errorbar(planar["ratio"], planar["psi0_deg"], yerr=planar.get("psi0_err_deg"),
                    fmt="s", mfc="none", color="0.4", capsize=3, label="planar DEM")
    xc = np.linspace(0.25, 1.0, 60)
    ax.plot(xc, clanet_psi0_deg(xc), ":", color="tab:green", lw=1.5,
            label="Clanet's water bells, cos Psi0 = 1 - 0.352 X^2")
    ax.plot(r, ideal, "D--", color="k", ms=5, lw=1, label="axisymmetric ideal fluid")
    widths = sorted({p["jet.width"] for p in pts}) if pts and "jet.width" in pts[0] else []
    ax.errorbar(r, y, yerr=e, fmt="o", capsize=3, color="tab:red",
                label="round DEM" + (f", D_jet = {', '.join(f'{w:g}' for w in widths)} d"
                                     if widths else "") + ": momentum flux out of the box")
    yf, ef = _col(pts, "psi0_region_deg"), _col(pts, "psi0_region_deg_err")
    if np.isfinite(yf).any():
        ax.errorbar(r, yf, yerr=ef, fmt="^", mfc="none", capsize=3, color="tab:purple",
                    label="round DEM: cone rule, D_jet/4 below the disk (psi0_region_deg)")
    ax.set_xscale("log")
    # plain ratios (the log axis's minor labels 3x10^-1, 4x10^-1 overlapped)
    ax.set_xticks([0.25, 0.5, 1, 2, 4], ["0.25", "0.5", "1", "2", "4"])
    ax.set_xticks([], minor=True)
    ax.set_xlabel("D_tar / D_jet")
    ax.set_ylabel("Psi0 (deg from the jet axis)")
    ax.set_title(f"the round jet's cone angle against the disk's width; {_seeds_note(pts)}",
                 fontsize=9)
    ax.legend(fontsize=7)
    numbers = {"ratio": r.tolist(), "psi0_ideal_deg": ideal.tolist(),
               "psi0_clanet_deg": clanet_psi0_deg(r).tolist(),
               "deficit_deg": (ideal - y).tolist(), "jet_width": widths,
               "engine_seconds": _col(pts, "engine_seconds").tolist(),
               "atom_steps": _col(pts, "atom_steps").tolist()}
    for name in ROUND_NUMBERS:
        numbers[name] = _col(pts, name).tolist()
        numbers[f"{name}_err"] = _col(pts, f"{name}_err").tolist()
    numbers["sentence"] = "; ".join(
        f"X = {x:g}: Psi0 {fmt(p, pe)} deg"
        + (f" (cone rule {fmt(q, qe)})" if math.isfinite(q) else "")
        + f", ideal fluid {i:.1f}" + (f", Clanet {c:.1f}" if math.isfinite(c) else "")
        for x, p, pe, q, qe, i, c in zip(r, y, e, yf, ef, ideal, numbers["psi0_clanet_deg"]))
    same = [p for p in pts if p["target.width_ratio"] == 1.0 and p.get("seeds")]
    if twin and twin.get("seeds") and same:
        numbers["planar_twin"] = _twin(same[0], twin)
        numbers["sentence"] += "; " + numbers["planar_twin"]["sentence"]
    return plots.save(fig, path, _prov(table, "round-jet sweep")), numbers


def _twin(round_point: dict, planar: dict) -> dict:
    """The round jet's D_tar = D_jet point beside the planar jet ``planar`` (both
    :func:`sweep.average` rows): each of :data:`TWIN_NUMBERS`, round and planar, with
    errors, and a sentence."""
    out: dict = {"seeds": planar["seeds"], "round_seeds": round_point["seeds"]}
    parts = []
    for name in TWIN_NUMBERS:
        a, b = round_point.get(name, math.nan), planar.get(name, math.nan)
        ae = round_point.get(f"{name}_err", math.nan)
        be = planar.get(f"{name}_err", math.nan)
        out[name] = {"round": a, "round_err": ae, "planar": b, "planar_err": be}
        if name == "engine_seconds":
            parts.append(f"engine {a / 60:.0f} against {b / 60:.1f} CPU min a run")
        elif name == "atom_steps":
            parts.append(f"{a:.2g} against {b:.2g} atom-steps")
        else:
            parts.append(f"{name} {fmt(a, ae)} against {fmt(b, be)}")
    out["sentence"] = (f"at D_tar = D_jet beside the planar jet of its grain size (seeds "
                       f"{', '.join(str(s) for s in planar['seeds'])}): " + ", ".join(parts))
    return out


def parameter(table, key, path, label) -> tuple[Path, dict]:
    """Psi0 and T_G (warm, hot) against one grain parameter (friction, restitution),
    with the change across the swept range and its error."""
    pts = _points(table, key)
    x = _col(pts, key)
    fig, (a1, a2) = plots.figure(1, 2, figsize=(10, 4.2))
    numbers: dict = {key: x.tolist()}
    for ax, names in ((a1, (("psi0_deg", "Psi0 (deg)", "o", "k"),)),
                      (a2, (("temperature_warm", "T_G warm", "+", "tab:blue"),
                            ("temperature_hot", "T_G target edge", "x", "tab:red")))):
        for name, lab, mark, colour in names:
            y, e = _col(pts, name), _col(pts, name + "_err")
            ax.errorbar(x, y, yerr=e, fmt=mark, ms=8, capsize=3, color=colour, label=lab)
            numbers[name] = {"values": y.tolist(), "errors": e.tolist(),
                             "change": float(y[-1] - y[0]) if y.size else math.nan,
                             "change_err": float(math.hypot(e[-1], e[0])) if y.size
                             else math.nan}
        ax.set_xlabel(label)
        ax.legend(fontsize=8)
    a2.set_yscale("log")
    a1.set_title("ejecta angle")
    a2.set_title("granular temperature (rho_jet U0^2)")
    widths = sorted({p["jet.width"] for p in pts}) if pts and "jet.width" in pts[0] else []
    fig.suptitle(f"{label}; D_jet = D_tar = {', '.join(f'{w:g}' for w in widths)} d; "
                 f"{_seeds_note(pts)}", fontsize=9)
    return plots.save(fig, path, _prov(table, f"{key} sweep")), numbers


def stick_slip(table, path) -> tuple[Path, dict]:
    """Stick against slip target at one size: Psi0 and the dead zone's height (the mean
    speed on the axis reaching 0.1 U0), beside Euler's."""
    pts = _points(table, "target.kind")
    kinds = [p["target.kind"] for p in pts]
    fig, (a1, a2) = plots.figure(1, 2, figsize=(9, 4))
    numbers: dict = {}
    for ax, name, err, ref, title in (
            (a1, "psi0_deg", "psi0_deg_err", "psi0_euler_deg", "Psi0 (deg)"),
            (a2, "dead_zone_height", "dead_zone_height_err", None,
             "dead zone height (D_tar): axis speed < 0.1 U0")):
        y, e = _col(pts, name), _col(pts, err)
        ax.errorbar(range(len(kinds)), y, yerr=e, fmt="o", capsize=4, ms=8)
        ax.set_xticks(range(len(kinds)), kinds)
        ax.set_xlim(-0.5, len(kinds) - 0.5)
        if ref and pts:
            ax.axhline(pts[0][ref], color="k", lw=1, label=f"Euler {pts[0][ref]:.2f}")
            ax.legend(fontsize=8)
        ax.set_title(title, fontsize=9)
        numbers[name] = dict(zip(kinds, y.tolist()))
        numbers[err] = dict(zip(kinds, e.tolist()))
    widths = sorted({p["jet.width"] for p in pts}) if pts and "jet.width" in pts[0] else []
    fig.suptitle(f"stick against slip target, D_jet = {', '.join(f'{w:g}' for w in widths)} d;"
                 f" {_seeds_note(pts)}", fontsize=9)
    return plots.save(fig, path, _prov(table, "target-kind sweep")), numbers


# -- extrapolation with curvature -------------------------------------------------------

#: Bounds of the exponent b of ``X_inf + a delta^b``. Below 0.3 the term changes little
#: over the decade of delta a sweep spans and trades off against X_inf (the fit cannot
#: tell them apart); above 3 it is flat at small delta and the data see only X_inf.
POWER_EXPONENT_BOUNDS = (0.3, 3.0)

#: A model is acceptable when the probability of a chi^2 at least as large as its own
#: (with its degrees of freedom) is at least this: the usual 5 % test.
CHI2_ACCEPT_P = 0.05

#: Models of :func:`extrapolation_fit`, in the order the rule tries them (fewest
#: parameters first): name -> number of parameters.
FIT_MODELS = {"linear": 2, "quadratic": 3, "power": 3}

FIT_RULE = ("the fewest-parameter model (linear, then quadratic or power law) whose chi^2 "
            f"has a p-value >= {CHI2_ACCEPT_P:g}; of two acceptable ones with as many "
            "parameters the smaller chi^2; if none is acceptable, the smallest reduced "
            "chi^2 (its errors scaled by it)")


def _fit_weights(err, n):
    """Errors to weigh with: a point without one gets the largest of the others; with
    none at all every point weighs the same (and the scatter sets the errors)."""
    good = np.isfinite(err) & (err > 0)
    w_err = np.where(good, err, np.max(err[good]) if good.any() else 1.0)
    return w_err, bool(good.any())


def _model_basis(name, x, b=None):
    """Design columns of a model linear in its parameters (for the power law at fixed b)."""
    if name == "linear":
        return np.vstack([np.ones_like(x), x]).T
    if name == "quadratic":
        return np.vstack([np.ones_like(x), x, x * x]).T
    return np.vstack([np.ones_like(x), x ** b]).T


def _wls(A, y, w_err):
    """Weighted least squares: (parameters, covariance, chi^2)."""
    Aw = A / w_err[:, None]
    cov = np.linalg.inv(Aw.T @ Aw)
    beta = cov @ (Aw.T @ (y / w_err))
    chi2 = float(np.sum(((y - A @ beta) / w_err) ** 2))
    return beta, cov, chi2


def _power_law(x, y, w_err):
    """X_inf + a x^b with b in POWER_EXPONENT_BOUNDS: (parameters [X_inf, a, b],
    covariance 3x3, chi^2, b at a bound). b minimises the profile chi^2 (for fixed b the
    model is linear): a grid, then a bounded scalar minimisation around its best point.
    The covariance is the inverse of J^T W J at the minimum; with b at a bound it is the
    one of (X_inf, a) at that b, b's row and column zero."""
    lo, hi = POWER_EXPONENT_BOUNDS

    def profile(b):
        return _wls(_model_basis("power", x, b), y, w_err)[2]

    grid = np.geomspace(lo, hi, 61)
    chi = np.array([profile(b) for b in grid])
    k = int(np.argmin(chi))
    a_lo, a_hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    res = minimize_scalar(profile, bounds=(a_lo, a_hi), method="bounded",
                          options={"xatol": 1e-8})
    b = float(res.x) if res.fun <= chi[k] else float(grid[k])
    beta, cov2, chi2 = _wls(_model_basis("power", x, b), y, w_err)
    at_bound = bool(b - lo < 1e-6 * lo or hi - b < 1e-6 * hi)
    cov = np.zeros((3, 3))
    if at_bound:
        cov[:2, :2] = cov2
    else:
        J = np.vstack([np.ones_like(x), x ** b, beta[1] * x ** b * np.log(x)]).T
        Jw = J / w_err[:, None]
        cov = np.linalg.inv(Jw.T @ Jw)
    return np.array([beta[0], beta[1], b]), cov, chi2, at_bound


def _gradient(name, params, x0):
    """d X(x0) / d parameters."""
    if name == "linear":
        return np.array([1.0, x0])
    if name == "quadratic":
        return np.array([1.0, x0, x0 * x0])
    _, a, b = params
    return np.array([1.0, x0 ** b, a * x0 ** b * math.log(x0)])


def model_value(fit: dict, x) -> tuple[np.ndarray, np.ndarray]:
    """The chosen model of an :func:`extrapolation_fit` at ``x`` and its 1-sigma error
    (from the scaled covariance, linearised); x > 0 for the power law, except x = 0."""
    x = np.atleast_1d(np.asarray(x, float))
    name, params = fit["model"], np.asarray(fit["params"], float)
    cov = np.asarray(fit["cov"], float)
    vals, errs = [], []
    for x0 in x:
        if name == "power" and x0 == 0.0:
            g = np.array([1.0, 0.0, 0.0])
            v = params[0]
        else:
            g = _gradient(name, params, x0)
            v = (params[0] + params[1] * x0 ** params[2] if name == "power"
                 else float(np.polyval(params[::-1], x0)))
        vals.append(v)
        errs.append(math.sqrt(max(float(g @ cov @ g), 0.0)))
    return np.array(vals), np.array(errs)


def extrapolation_fit(x, y, err, x_eval=1 / 200) -> dict:
    """X(delta) fitted with curvature allowed, extrapolated to delta -> 0 and at ``x_eval``.

    Models: ``linear`` X_inf + a delta, ``quadratic`` X_inf + a delta + c delta^2,
    ``power`` X_inf + a delta^b (b in :data:`POWER_EXPONENT_BOUNDS`), weighted least
    squares with weights 1/err^2. The one used is chosen by :data:`FIT_RULE`: a model
    needs at least one degree of freedom to be tested, so with 3 points only the linear
    one is, and with 2 it is the only one (chi^2 NaN). Errors come from the model's
    covariance scaled by its reduced chi^2 when that is above 1 (never down), as in
    :func:`linear_fit` (``x_inf_err_stat``, ``at_eval_err_stat``). ``model_spread`` is
    how much the choice of model moves the extrapolation: the rms distance of the tested
    models' X_inf from the chosen one's, weighted by their Akaike weights
    ``exp(-AIC/2)``, ``AIC = chi^2 + 2 k`` (0 without a second tested model, or without
    errors). The quoted ``x_inf_err`` and ``at_eval_err`` are the statistical error and
    this spread added in quadrature: on a curved synthetic (tests/test_studies.py) the
    statistical error alone understated the scatter of the extrapolation 3 to 5 times,
    whenever a wrong model of the same order fitted the points as well.

    Parameters
    ----------
    x, y, err : array_like, shape (n,)
        delta = D_grain/D_tar (> 0), the quantity and its 1-sigma error (NaN or 0: no
        error, see :func:`linear_fit`). Points with a non-finite x or y are dropped.
    x_eval : float
        Where to evaluate the fit besides delta = 0 (default 1/200, the paper's grains).

    Returns
    -------
    dict
        ``model``, ``x_inf``, ``x_inf_err``, ``at_eval``, ``at_eval_err``, ``x_eval``,
        ``x_inf_err_stat``, ``at_eval_err_stat``,
        ``chi2`` (reduced; NaN without a degree of freedom), ``dof``, ``p_value``,
        ``params`` and ``cov`` (scaled; for :func:`model_value`), ``b_at_bound``,
        ``model_spread``, ``model_spread_at_eval``, ``models`` (each tried model's
        x_inf, x_inf_err, chi2, dof, p_value, acceptable), ``rule``, ``n``.
    """
    x, y, err = (np.asarray(v, float) for v in (x, y, err))
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, err = x[ok], y[ok], err[ok]
    n = int(x.size)
    nan = math.nan
    empty = {"model": None, "x_inf": nan, "x_inf_err": nan, "at_eval": nan,
             "at_eval_err": nan, "x_eval": float(x_eval), "chi2": nan, "dof": 0,
             "p_value": nan, "params": [], "cov": [], "b_at_bound": False,
             "x_inf_err_stat": nan, "at_eval_err_stat": nan,
             "model_spread": nan, "model_spread_at_eval": nan, "models": {},
             "rule": FIT_RULE, "n": n}
    if n < 2 or np.ptp(x) == 0:
        return empty
    if np.any(x <= 0):
        raise ValueError(f"extrapolation_fit: delta must be > 0, got {x.min():g}")
    w_err, has_errors = _fit_weights(err, n)
    fits = {}
    for name, k in FIT_MODELS.items():
        dof = n - k
        if dof < 0 or (dof == 0 and name != "linear"):
            continue
        if name == "power":
            params, cov, chi2, at_bound = _power_law(x, y, w_err)
        else:
            params, cov, chi2 = _wls(_model_basis(name, x), y, w_err)
            at_bound = False
        red = chi2 / dof if dof > 0 else nan
        p = float(chi2_dist.sf(chi2, dof)) if dof > 0 and has_errors else nan
        if not has_errors:  # the scatter is all there is
            scale = red if math.isfinite(red) else nan
        else:
            scale = max(1.0, red) if math.isfinite(red) else 1.0
        fits[name] = dict(k=k, params=params, cov=cov * scale, chi2=red, dof=dof,
                          p_value=p, acceptable=bool(p >= CHI2_ACCEPT_P), b_at_bound=at_bound)
    chosen = None
    for k in sorted(set(FIT_MODELS.values())):
        ok_k = [m for m, f in fits.items() if f["k"] == k and f["acceptable"]]
        if ok_k:
            chosen = min(ok_k, key=lambda m: fits[m]["chi2"])
            break
    if chosen is None:
        tested = [m for m, f in fits.items() if math.isfinite(f["chi2"])]
        chosen = (min(tested, key=lambda m: (fits[m]["chi2"], fits[m]["k"])) if tested
                  and has_errors else "linear")
    out = dict(empty)
    models = {}
    for name, f in fits.items():
        fit = {"model": name, "params": f["params"], "cov": f["cov"]}
        v, e = model_value(fit, [0.0, x_eval])
        models[name] = {"x_inf": float(v[0]), "x_inf_err": float(e[0]),
                        "at_eval": float(v[1]), "at_eval_err": float(e[1]),
                        "chi2": f["chi2"], "dof": f["dof"], "p_value": f["p_value"],
                        "acceptable": f["acceptable"], "b_at_bound": f["b_at_bound"],
                        "params": f["params"].tolist()}
    c = models[chosen]
    # Akaike weights of the tested models (chi^2 with the points' own errors + 2 k)
    tested = [m for m in fits if fits[m]["dof"] > 0] if has_errors else []
    aic = np.array([fits[m]["chi2"] * fits[m]["dof"] + 2 * fits[m]["k"] for m in tested])
    w = np.exp(-0.5 * (aic - aic.min())) if tested else np.zeros(0)
    w = w / w.sum() if tested else w
    spread = math.sqrt(sum(wi * (models[m]["x_inf"] - c["x_inf"]) ** 2
                           for wi, m in zip(w, tested))) if tested else 0.0
    spread_eval = math.sqrt(sum(wi * (models[m]["at_eval"] - c["at_eval"]) ** 2
                                for wi, m in zip(w, tested))) if tested else 0.0
    for wi, m in zip(w, tested):
        models[m]["akaike_weight"] = float(wi)
    out.update(model=chosen, x_inf=c["x_inf"], x_inf_err=c["x_inf_err"],
               at_eval=c["at_eval"], at_eval_err=c["at_eval_err"], chi2=c["chi2"],
               dof=c["dof"], p_value=c["p_value"], params=c["params"],
               cov=fits[chosen]["cov"].tolist(), b_at_bound=c["b_at_bound"],
               model_spread=spread, model_spread_at_eval=spread_eval, models=models,
               x_inf_err_stat=c["x_inf_err"], at_eval_err_stat=c["at_eval_err"])
    out["x_inf_err"] = math.hypot(c["x_inf_err"], spread)
    out["at_eval_err"] = math.hypot(c["at_eval_err"], spread_eval)
    return out


#: The quantities :func:`grain_size` extrapolates with :func:`extrapolation_fit`, each
#: with its axis label and reference lines (value, label) or points (value, label,
#: delta): the paper's number where the paper gives one, the perfect fluid's otherwise.
EXTRAPOLATED = {
    "psi0_deg": ("Psi0 (deg)", ((51.0, "paper's DEM 51 deg"),)),
    "exit_speed": ("exit speed / U0", ((1.0, "Euler (no dissipation) 1"),)),
    "temperature_warm": ("T_G warm / (rho_jet U0^2)",
                         ((1e-3, "paper: about 1e-3 at D_tar/D_grain = 200", 1 / 200),)),
    "temperature_hot": ("T_G target edge / (rho_jet U0^2)", ()),
    "euler_speed_rms": ("|u| rms vs Euler (U0)", ((0.0, "Euler 0"),)),
    "euler_pressure_rms": ("p rms vs Euler (rho U0^2)", ((0.0, "Euler 0"),)),
    # issue 20 items 4-6: does the loss, the friction and the early deceleration stay
    # finite as the grains shrink (a yield friction mu_s), or vanish (the perfect fluid)?
    "budget_dissipation": ("box: dissipated / energy in", ((0.0, "Euler (no loss) 0"),)),
    "mu_eff_median": ("mu_eff = |tau|/p median near the target",
                      ((0.0, "a fluid without yield stress 0"),)),
    "inertial_number_median": ("inertial number I median near the target",
                               ((0.0, "quasi-static 0"),)),
    "axis_departure_height": ("height where the axis speed leaves Euler's (D_jet)", ()),
    "axis_pressure_excess": ("axis pressure DEM - Euler at 1-1.6 D_jet (rho U0^2)",
                             ((0.0, "Euler 0"),)),
}


def _fit_figure(x, y, e, fit, label, refs, path, provenance) -> Path:
    """One quantity against delta: the points, the chosen fit with its 1-sigma band from
    delta = 0, its extrapolation and the reference lines."""
    fig, ax = plots.figure(figsize=(6, 4.5))
    ax.errorbar(x, y, yerr=e, fmt="o", color="k", capsize=3, label="DEM (mean over seeds)")
    if fit["model"] is not None and math.isfinite(fit["x_inf"]):
        xf = np.linspace(0.0, x.max() * 1.1, 200)
        v, s = model_value(fit, xf)
        ax.plot(xf, v, "-", color="tab:blue", lw=1,
                label=f"{fit['model']} fit, chi2/dof {fit['chi2']:.2g} ({fit['dof']} dof)")
        ax.fill_between(xf, v - s, v + s, color="tab:blue", alpha=0.25, lw=0,
                        label="1 sigma (statistical)")
        ax.errorbar([0.0], [fit["x_inf"]], yerr=[fit["x_inf_err"]], fmt="*", ms=10,
                    color="tab:blue", capsize=3,
                    label=f"X_inf {fit['x_inf']:.4g} +- {fit['x_inf_err']:.2g} "
                          f"(model spread {fit['model_spread']:.2g})")
        ax.errorbar([fit["x_eval"]], [fit["at_eval"]], yerr=[fit["at_eval_err"]], fmt="D",
                    ms=5, color="tab:green", capsize=3,
                    label=f"at D_grain/D_tar = 1/{1 / fit['x_eval']:g}: "
                          f"{fit['at_eval']:.4g} +- {fit['at_eval_err']:.2g}")
    for k, ref in enumerate(refs):
        if len(ref) == 3:
            ax.plot([ref[2]], [ref[0]], "s", mfc="none", color="tab:red", ms=8, label=ref[1])
        else:
            ax.axhline(ref[0], color=("tab:red", "0.2")[k % 2], lw=1, ls=(":", "-")[k % 2],
                       label=ref[1])
    ax.axvline(1 / 200, color="0.6", lw=0.8, ls=":")
    ax.set_xlim(left=-0.002)
    ax.set_xlabel("delta = D_grain / D_tar")
    ax.set_ylabel(label)
    ax.set_title(f"{label}: extrapolation to delta -> 0", fontsize=9)
    ax.legend(fontsize=7)
    return plots.save(fig, path, provenance)


def grain_size_fits(table, path) -> dict:
    """:func:`extrapolation_fit` of each :data:`EXTRAPOLATED` quantity against
    D_grain/D_tar, one figure each (``<path stem>_<key>.png`` beside ``path``).

    Returns {key: {"fit": the fit, "continuum_fit", "continuum_fit_err" (X_inf and its
    error, the model spread included), "at_200_fit", "at_200_fit_err", "model", "chi2"
    (reduced), "figure"}}. For Psi0 the Euler value (psi0_euler_deg of the points)
    is drawn too.
    """
    pts = _points(table, "grain_to_target")
    x = _col(pts, "grain_to_target")
    path = Path(path)
    out = {}
    for key, (label, refs) in EXTRAPOLATED.items():
        if not pts or key not in pts[0]:
            continue
        y, e = _col(pts, key), _col(pts, key + "_err")
        fit = extrapolation_fit(x, y, e, x_eval=1 / 200)
        if key == "psi0_deg" and "psi0_euler_deg" in pts[0]:
            refs = refs + ((pts[0]["psi0_euler_deg"],
                            f"Euler {pts[0]['psi0_euler_deg']:.2f}"),)
        fig = _fit_figure(x, y, e, fit, label, refs,
                          path.with_name(f"{path.stem}_{key}{path.suffix or '.png'}"),
                          _prov(table, f"grain-size sweep, {key}"))
        out[key] = {"values": y.tolist(), "errors": e.tolist(),
                    "fit": fit, "model": fit["model"], "chi2": fit["chi2"],
                    "continuum_fit": fit["x_inf"], "continuum_fit_err": fit["x_inf_err"],
                    "at_200_fit": fit["at_eval"], "at_200_fit_err": fit["at_eval_err"],
                    "figure": str(fig)}
    return out


#: the headline numbers a convergence study follows, with their labels
CONVERGENCE_NUMBERS = (("psi0_deg", "Psi0 (deg)"), ("exit_speed", "exit speed (U0)"),
                       ("temperature_warm", "T_G warm"), ("temperature_hot", "T_G hot"),
                       ("euler_speed_rms", "speed rms vs Euler"),
                       ("budget_dissipation", "dissipated / in"),
                       ("divergence_median", "divergence median"),
                       ("vorticity_median", "vorticity median"))
#: the medians whose moves the signed fields judge (granjet.studies.fieldcheck)
MEDIAN_FIELDS = {"divergence_median": "divergence", "vorticity_median": "curl"}
#: a change is resolved when it exceeds this many of its errors (the seed errors of the
#: two points, in quadrature)
RESOLVED = 2.0
#: a median is signal, not noise, when above this many times its noise floor (the
#: floor's own scatter between seeds is ~10-20 %: docs/results.md)
SIGNAL_OVER_FLOOR = 1.5


def convergence(table, key, path, label, default) -> tuple[Path, dict]:
    """A numerical knob (rigidity, time step, window, bins, box, feed): each headline
    number against the knob, its change from the knob's default value beside the error
    of that change (the two points' seed errors in quadrature), and the verdict:
    converged when no change exceeds :data:`RESOLVED` errors."""
    pts = _points(table, key)
    x = _col(pts, key)
    at = np.flatnonzero(np.isclose(x, default))
    numbers: dict = {key: x.tolist(), "default": default, "changes": {}}
    fig, axes = plots.figure(2, 4, figsize=(14, 6))
    resolved = []
    numbers["floors"] = {}
    for ax, (name, lab) in zip(np.ravel(axes), CONVERGENCE_NUMBERS):
        y, e = _col(pts, name), _col(pts, name + "_err")
        ax.errorbar(x, y, yerr=e, fmt="o", capsize=3, ms=6)
        if pts and name + "_floor" in pts[0]:
            # the median of pure noise with the same window: falls with it as 1/sqrt(T)
            floor = _col(pts, name + "_floor")
            ax.plot(x, floor, "x--", color="0.5", lw=1, label="noise floor")
            ax.legend(fontsize=7)
            numbers["floors"][name] = {"median": y.tolist(), "floor": floor.tolist()}
        if at.size:
            ax.axvline(default, color="0.7", lw=1, zorder=0)
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel(label, fontsize=8)
        if not at.size:
            continue
        k = int(at[0])
        rows = []
        for i in range(len(x)):
            if i == k:
                continue
            change, err = float(y[i] - y[k]), float(math.hypot(e[i], e[k]))
            big = math.isfinite(err) and err > 0 and abs(change) > RESOLVED * err
            rows.append({key: float(x[i]), "change": change, "change_err": err,
                         "resolved": bool(big)})
            if big:
                resolved.append(f"{name} at {key} = {x[i]:g}")
        numbers["changes"][name] = rows
    # the field test, on the runs of the points drawn (finished, with their seeds)
    rows = [r for r in load(table).get("rows", [])
            if r.get(key) is not None and np.isclose(x, r[key]).any()]
    numbers["fields"], numbers["fields_missing"] = fieldcheck.field_changes(rows, key,
                                                                            default)
    if key.startswith(ANALYSIS_ONLY):
        # the point is the default's trajectory analysed another way
        # (granjet.studies.sweep.trajectory_of): its field differences are not independent
        # of the default's, so the seed pairs are no yardstick and the field test judges none
        for f in numbers["fields"].values():
            f["changes"] = []   # kept: the yardsticks, which scale the floors
    numbers["median_moves"], numbers["field_changes"] = [], []
    for name, field in MEDIAN_FIELDS.items():
        moved = {r[key] for r in numbers["changes"].get(name, []) if r["resolved"]}
        test = {r[key]: r for r in numbers["fields"].get(field, {}).get("changes", [])}
        for v in sorted(moved):
            if v in test and not test[v]["resolved"]:
                # the median moved, the signed field did not: noise, not a change
                resolved.remove(f"{name} at {key} = {v:g}")
                numbers["median_moves"].append(f"{name} at {key} = {v:g}")
        numbers["field_changes"] += [f"the {field} field at {key} = {r[key]:g}"
                                     for r in test.values() if r["resolved"]]
    numbers["converged"] = bool(at.size) and not resolved and not numbers["field_changes"]
    numbers["resolved_changes"] = resolved
    widths = sorted({p["jet.width"] for p in pts}) if pts and "jet.width" in pts[0] else []
    fig.suptitle(f"numerical convergence in {label} (default {default:g}); D_jet = "
                 f"{', '.join(f'{w:g}' for w in widths)} d; {_seeds_note(pts)}", fontsize=10)
    return plots.save(fig, path, _prov(table, f"{key} convergence")), numbers


def convergence_sentence(name: str, key: str, label: str, numbers: dict) -> str:
    """One sentence: is the study converged in its knob, and what moved if not."""
    if not numbers.get("changes"):
        return f"{name} ({label}): not measured (no point at the default)"
    values = ", ".join(f"{v:g}" for v in numbers[key])
    if numbers["converged"]:
        text = (f"{name} ({label} = {values}): converged: no headline number moves by "
                f"more than {RESOLVED:g} of its errors from the default "
                f"{numbers['default']:g}"
                + (" but a median whose field does not move" if numbers.get("median_moves")
                   else ""))
    else:
        moved = numbers["resolved_changes"]
        fields = numbers.get("field_changes", [])
        text = (f"{name} ({label} = {values}): not converged: "
                + ("; ".join(moved) + f" move by more than {RESOLVED:g} errors from the "
                   f"default {numbers['default']:g}" if moved else "")
                + ("; " if moved and fields else "")
                + ("; ".join(fields) + " differ from the default's beyond their seed "
                   "pairs' yardstick" if fields else ""))
    text += "".join(f"; {verdict}" for verdict in field_verdicts(key, numbers))
    return text + "".join(f"; {verdict}" for verdict in floor_verdicts(numbers))


def field_verdicts(key: str, numbers: dict) -> list[str]:
    """Per signed field (divergence, curl): its chi2/dof against the default's at each
    knob value beside the seed pairs' yardstick, and the medians' moves it overrules."""
    out = []
    for name, label in fieldcheck.FIELDS:
        f = numbers.get("fields", {}).get(name)
        if not f or not f["changes"]:
            continue
        vals = ", ".join(f"{r['chi2_dof']:.2f} at {r[key]:g}" for r in f["changes"])
        shifts = ", ".join(f"{_shift(r, f)} at {r[key]:g}" for r in f["changes"])
        moved = [r for r in f["changes"] if r["resolved"]]
        out.append(f"{label} against the default's: chi2/dof {vals} (seed pairs "
                   f"{f['yardstick']:.2f} ± {f['yardstick_sd']:.2f} over "
                   f"{len(f['seed_pairs'])}), mean shift {shifts}: "
                   + ("changed at " + ", ".join(f"{r[key]:g}" for r in moved) if moved
                      else "unchanged"))
    if key.startswith(ANALYSIS_ONLY) and numbers.get("fields"):
        out.append("no field test: this knob's points are the default's trajectory "
                   "analysed another way, so seed pairs are no yardstick for their "
                   "differences")
    if numbers.get("fields_missing"):
        out.append(f"{numbers['fields_missing']} runs have no stored field to test "
                   "(analysed before fields.h5 kept near_region: re-analyse them)")
    if numbers.get("median_moves"):
        out.append("the move of " + ", ".join(numbers["median_moves"]) + " is not in the "
                   "signed field, which is unchanged: a move of the noise under |.|, not "
                   "counted")
    return out


def _shift(r: dict, f: dict) -> str:
    """A field's mean shift with its error, scaled by the seed pairs' rms pull."""
    return f"{r['shift']:+.2g} ± {r['shift_err'] * f['shift_scale']:.2g}"


def convergence_table(knobs: dict, labels: dict) -> str:
    """The knob studies as one markdown table: a row per knob value away from the default,
    each headline number's change from the default with its error (bold when resolved:
    more than :data:`RESOLVED` errors), and per knob its verdict sentence below.

    ``knobs``: study name -> :func:`convergence`'s numbers (with ``sentence``); ``labels``:
    study name -> (key, label)."""
    names = [n for n, _ in CONVERGENCE_NUMBERS]
    head = ("| knob | value (default) | " + " | ".join(lab for _, lab in CONVERGENCE_NUMBERS)
            + "".join(f" | {lab}: chi2/dof (seeds'); mean shift"
                      for _, lab in fieldcheck.FIELDS)
            + " |\n|" + " --- |" * (len(names) + len(fieldcheck.FIELDS) + 2))
    rows, sentences = [], []
    for study, numbers in knobs.items():
        if not numbers.get("changes"):
            continue
        key, label = labels[study]
        values = sorted({r[key] for rows_ in numbers["changes"].values() for r in rows_})
        for v in values:
            cells = []
            for name in names:
                r = next((r for r in numbers["changes"].get(name, []) if r[key] == v), None)
                if r is None or not math.isfinite(r["change"]):
                    cells.append("-")
                    continue
                cell = f"{r['change']:+.2g} ± {r['change_err']:.2g}"
                cells.append(f"**{cell}**" if r["resolved"] else cell)
            for field, _ in fieldcheck.FIELDS:
                f = numbers.get("fields", {}).get(field, {})
                r = next((r for r in f.get("changes", []) if r[key] == v), None)
                if r is None or not math.isfinite(r["chi2_dof"]):
                    cells.append("-")
                    continue
                cell = (f"{r['chi2_dof']:.2f} ({f['yardstick']:.2f} ± "
                        f"{f['yardstick_sd']:.2f}); {_shift(r, f)}")
                cells.append(f"**{cell}**" if r["resolved"] else cell)
            rows.append(f"| {label} | {v:g} ({numbers['default']:g}) | " + " | ".join(cells)
                        + " |")
        sentences.append(f"- {numbers.get('sentence', study)}")
    return "\n".join([head, *rows, "", *sentences]) + "\n"


def floor_verdicts(numbers: dict) -> list[str]:
    """For each median with a noise floor (divergence, vorticity), across the knob's
    values: signal when it stays above :data:`SIGNAL_OVER_FLOOR` floors at every value,
    noise when it is within that of its floor at the knob's largest value.

    A floor is made from the blocks, which miss the slow part of the noise; where the
    field test's seed pairs measured by how much (their chi2/dof k^2 > 1,
    :mod:`granjet.studies.fieldcheck`), the floors are scaled by k first, and the
    sentence says so."""
    out = []
    for name, f in numbers.get("floors", {}).items():
        med, floor = np.asarray(f["median"]), np.asarray(f["floor"])
        field = numbers.get("fields", {}).get(MEDIAN_FIELDS.get(name), {})
        k = math.sqrt(max(1.0, field.get("yardstick", 1.0)))
        floor = floor * k
        ok = np.isfinite(med) & np.isfinite(floor) & (floor > 0)
        if not ok.any():
            continue
        ratio = med[ok] / floor[ok]
        kind = ("signal (it stays above its floor)" if ratio.min() > SIGNAL_OVER_FLOOR
                else "noise (it is at its floor)" if ratio[-1] <= SIGNAL_OVER_FLOOR
                else "partly noise")
        scaled = f" (x{k:.2f}: the slow noise the seeds show)" if k > 1 else ""
        out.append(f"{name.replace('_', ' ')} {_span(med[ok])} against its noise floor "
                   f"{_span(floor[ok])}{scaled}: {kind}")
    return out


def _span(v) -> str:
    return f"{v[0]:.3g}" if len(v) == 1 else f"{v[0]:.3g} -> {v[-1]:.3g}"
