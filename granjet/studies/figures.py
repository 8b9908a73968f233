"""The paper's studies as figures made from a sweep table (``sweep.json``).

Each function takes a table (:func:`granjet.sweep.table`'s dict, or a directory holding
``sweep.json``), draws one PNG and returns ``(path, numbers)``: the fitted numbers it
shows, for the index page and the README. They work on any sweep that varies their key.

Fits are weighted least squares (weights 1/err^2 from the points' errors of the mean);
the parameters' errors come from the covariance, scaled up by the reduced chi^2 when the
points scatter more than their errors say (never down), so an error bar here is at least
what the spread of the points around the fit implies.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granjet.analysis import plots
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
    against D_grain/D_tar, each with a linear fit extrapolated to D_grain/D_tar -> 0."""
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
