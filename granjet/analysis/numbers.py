"""The headline numbers: one registry of what each is, and how it is written for people.

Every number granjet reports (summary.json's ``analysis`` and ``simulation`` sections) is
listed once in :data:`NUMBERS`, with its unit, its definition, the key of its error bar
and the tables that carry it; the analysis writes summary.json's ``units`` and
``definitions`` from :data:`UNITS` and :data:`DEFINITIONS`, replicas and sweeps combine
the numbers their table lists, ``granjet paper`` and the command line print them with
:func:`fmt`. A number added here appears everywhere at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from granjet.fields.ejecta import ERROR_RULE

#: the units of the analysis's numbers, by number or group (summary.json ``units``)
UNITS = {"temperature": "rho_jet U0^2", "p_max": "rho_jet U0^2",
         "exit_speed": "U0", "target_force": "rho_jet U0^2 D_jet",
         "target_centre_pressure": "rho_jet U0^2", "euler_pressure": "rho_jet U0^2",
         "divergence": "U0/D_tar", "vorticity": "U0/D_tar", "euler_speed": "U0",
         "euler_p": "p/p_max", "psi0": "deg from the downward jet axis",
         "free_surface_offset": "D_jet", "window_time": "D_tar/U0",
         "dead_zone_height": "D_tar", "axis_departure_height": "D_jet",
         "axis_pressure_excess": "rho_jet U0^2", "mu_eff": "1", "inertial_number": "1",
         "energy_in_kinetic": "rho_jet U0^3 D_jet", "sheet_thickness": "D_jet",
         "sheet_flux": "rho_jet U0 D_jet"}

#: what each number (or group of numbers) is (summary.json ``definitions``)
DEFINITIONS = {
    "temperature_warm": "mean T_G over valid bins with |x| < D_tar/2, 0 < y < D_tar/4",
    "temperature_hot": "mean T_G over valid bins within D_tar/8 of a target edge, above it",
    "temperature": "T_G = (K_xx + K_yy)/2, K the kinetic stress about the local mean "
                   "velocity field (a mass-weighted linear fit of the velocity in each bin), "
                   "over rho_jet U0^2",
    "divergence": "|D_tar div<u>/U0| over valid bins within 1 D_jet of the target, "
                  "at least one bin inside the DEM jet (packing >= half the jet's)",
    "vorticity": "D_tar |curl<u>|/U0, same bins as divergence",
    "euler": "DEM - Euler over valid bins inside the Euler fluid, at least one bin inside "
             "the DEM jet, within 1 D_jet of the target",
    "p_max": "pressure on the target at its centre, from the target's contact forces on "
             "the strip |x| < bin_size (without wall columns in the dumps: the mean "
             "pressure of the bins beside x = 0 in the first row above the target)",
    "exit_speed": "the sheets' momentum flux out of the control box over their mass flux "
                  "(|F| / Mdot, the flux of psi0), in U0",
    "exit_speed_region": "speed of the mean velocity of the grains of psi0_region, in U0",
    "target_force": "mean y force of the grains on the target over the window, from the "
                    "ledger (averaged over steps), in rho_jet U0^2 D_jet; _euler: 1 - cos Psi0; "
                    "target_face_force: the sum of target_profile's strips (target.csv)",
    "target_profile": "pressure on the target in strips of x (its force on the grains "
                      "above it; on a stick target with what holds the stuck grains), "
                      "averaged over the steps of the window (target.csv), rho_jet U0^2",
    "feed_force": "mean y force holding the feed rigid takes (what fix setforce removes), "
                  "in rho_jet U0^2 D_jet; feed_load_fraction = feed_force / target_force",
    "momentum_closure": "target_force / (flux_in U0 - flux_out exit_speed cos Psi0 + "
                        "feed_force) - 1: the steady y-momentum balance of the grains below "
                        "the flux line",
    "floor": "_floor: the statistic of a field with the window mean's noise and no signal: "
             "balanced sign flips of the block fields about their mean",
    "centreline_packing": "packing fraction at heights (D_jet) above the target, within "
                          "D_jet/4 of the axis; feed: the jet's packing",
    "psi0": "direction of the momentum the two sheets carry out of the control box "
            "(its sides and bottom, the contact stress across them counted): atan2(F_x, "
            "-F_y), the left sheet mirrored; the same through any box in a steady flow "
            "(granjet.fields.ejecta); psi0_method says which estimator gave it (flux, or "
            "region for in-situ sums made before the in-situ path summed the flux)",
    "psi0_region": "direction of the mean velocity of mobile grains beyond the target edge "
                   "and below its surface by D_jet/4, moving away from the axis: weighted "
                   "by their time in that region, so it depends on the box (granjet's psi0 "
                   "before 2026-12-18)",
    "free_surface_offset": "distance from points of the DEM half-packing contour within "
                           "1.5 D_jet of the target (and more than one bin from it, where "
                           "the contour traces the wall) to the Euler free streamlines",
    "dead_zone_height": "height above the target, in D_tar, at which the mean speed on "
                        "the axis (bins within D_tar/8 of it) first reaches 0.1 U0; _euler: "
                        "the same of the Euler field on the same bins",
    "errors": "_err: std over blocks / sqrt(blocks - 1), except psi0_err_deg and "
              "exit_speed_err (see psi0_error)",
    "psi0_error": "psi0_err_deg, exit_speed_err: " + ERROR_RULE + "; each estimate "
                  "under its own key (psi0_err_blocks_deg is the block error alone)",
    "axis_departure_height": "height on the axis (bins within D_tar/8 of it), in D_jet, "
                             "where the DEM speed, coming down from the flux line, first "
                             "differs from Euler's by more than 0.02 U0 (linear between "
                             "bin centres)",
    "axis_pressure_excess": "mean of DEM - Euler pressure on the axis between 1 and 1.6 "
                            "D_jet above the target, rho_jet U0^2",
    "mu_eff": "median over the divergence's bins (within 1 D_jet of the target, inside "
              "the DEM jet) of the effective friction |tau|/p, tau the deviatoric part of "
              "the stress (contact + kinetic)",
    "inertial_number": "median over the same bins of I = gamma_dot d / sqrt(p/rho_grain), "
                       "gamma_dot = 2 |D'| the deviatoric strain rate of the mean "
                       "velocity field (simple shear u_x = g y: gamma_dot = g)",
    "budget": "budgets of a control box around the target (granjet.fields.budget; sides "
              "half a jet width inside the simulation box, top 2 D_jet up, strips 2 d "
              "wide): mass out through the sides and bottom over in through the top; "
              "budget_momentum_closure: target force / (the jet's inflow from the "
              "engine, flux_in U0 + feed push, plus the net y-momentum outflow through "
              "the sides and bottom, contact stress counted) - 1; "
              "budget_momentum_closure_top: the same with the inflow read from the top "
              "strip (its snapshot contact stress reads low); "
              "energy out (translation, rotation, stress work) over in; dissipated = "
              "(in - out) / in; budget_energy_out_mean: the mean flow's kinetic energy "
              "out (from the fields along the sides), _fluctuation: the rest of the "
              "translational outflow (the grains' fluctuations), _rotation: their spins, "
              "_stress: the contact stress's work, each over the inflow",
    "energy": "where the energy goes (granjet.engines.contact_probe): the power the "
              "contacts dissipate inside the control box, sampled from the engine every "
              "few steps over a few chunks after the run's last checkpoint (energy_probe."
              "json; granjet run: 2 chunks every 5 steps, granjet energy: longer), over "
              "the box's energy inflow: dissipation_normal (normal damping of grain "
              "contacts), _tangential (tangential damping of sticking contacts), _sliding "
              "(the rest of the tangential work: Coulomb sliding, and the spring energy "
              "slips lose), _target (normal damping of the target's contacts), _contacts "
              "(their sum), _work_tangential (-F_t . v_t of every grain contact); "
              "energy_closure = budget_dissipation - dissipation_contacts (0: the "
              "contacts account for every loss); errors from the per-sample series' "
              "autocorrelation",
    "sheet": "the outgoing sheet across the normal to Psi0 through the point 0.5 D_jet "
             "from the target edge along Psi0, 1 D_jet to either side (mean fields, "
             "both sides): sheet_thickness, its equivalent thickness at the jet's "
             "density (integral of rho/rho_jet), in "
             "D_jet; sheet_thickness_mass, what mass conservation at the exit speed "
             "makes it, 1/(2 exit_speed); sheet_flux, its mass flux over rho_jet U0 "
             "D_jet (1/2 per side)",
    "energy_in_kinetic": "kinetic-energy flux of the jet into the box, 1/2 Mdot U0^2, "
                         "Mdot the box's mass inflow, in rho_jet U0^3 D_jet (1/2 for a "
                         "jet at its packing and U0)",
}


#: the tables a number can be in: replicas (``granjet run --replicas``) and sweeps
#: (``granjet sweep``, ``granjet paper``)
TABLES = ("replicas", "sweep")


@dataclass(frozen=True)
class Number:
    """One headline number.

    ``name`` is its key in summary.json's ``section``; ``group`` the key of its unit in
    :data:`UNITS` and ``about`` of its definition in :data:`DEFINITIONS` (default: the
    name, then the group); ``err`` the
    key of its error bar (None: it has none); ``tables`` the tables that carry it, with
    an error of the mean over seeds if ``combine`` (else the plain mean, a cost).
    """

    name: str
    label: str
    section: str = "analysis"
    group: str | None = None
    about: str | None = None
    err: str | None = ""
    tables: tuple[str, ...] = TABLES
    combine: bool = True

    @property
    def err_key(self) -> str | None:
        """The key of its error bar in the same section, or None."""
        if self.err is None:
            return None
        return self.err or f"{self.name}_err"

    @property
    def unit(self) -> str:
        return UNITS.get(self.group or self.name, "1")

    @property
    def definition(self) -> str:
        for key in (self.about, self.name, self.group):
            if key in DEFINITIONS:
                return DEFINITIONS[key]
        return ""


NUMBERS = (
    Number("psi0_deg", "ejecta angle Psi0", group="psi0", err="psi0_err_deg"),
    Number("exit_speed", "exit speed"),
    Number("psi0_region_deg", "Psi0, region estimator", group="psi0",
           err="psi0_region_err_deg"),
    Number("exit_speed_region", "exit speed, region estimator", group="exit_speed"),
    Number("temperature_warm", "T_G warm", group="temperature"),
    Number("temperature_hot", "T_G hot", group="temperature"),
    Number("divergence_median", "divergence median", group="divergence"),
    Number("vorticity_median", "vorticity median", group="vorticity"),
    # the medians of the same estimators on the frames' scatter alone (docs/method.md):
    # a median at its floor is noise, above it signal
    Number("divergence_median_floor", "divergence noise floor", group="divergence",
           about="floor", err=None, tables=("sweep",)),
    Number("vorticity_median_floor", "vorticity noise floor", group="vorticity",
           about="floor", err=None, tables=("sweep",)),
    Number("euler_speed_rms", "DEM - Euler speed rms", group="euler_speed", about="euler"),
    Number("euler_p_rms", "DEM - Euler p/p_max rms", group="euler_p", about="euler"),
    Number("euler_pressure_rms", "DEM - Euler p rms", group="euler_pressure",
           about="euler"),
    Number("p_max", "p_max"),
    Number("target_force", "force on the target"),
    Number("target_centre_pressure", "pressure at the target centre",
           about="target_profile"),
    Number("feed_load_fraction", "feed load fraction", group="feed_force"),
    Number("momentum_closure", "momentum closure"),
    Number("dead_zone_height", "dead zone height"),
    Number("axis_departure_height", "axis leaves Euler at"),
    Number("axis_pressure_excess", "axis pressure excess"),
    Number("budget_mass_out_over_in", "box: mass out/in", about="budget"),
    Number("budget_momentum_closure", "box: momentum closure", about="budget"),
    Number("budget_energy_out_over_in", "box: energy out/in", about="budget"),
    Number("budget_dissipation", "box: dissipated / in", about="budget"),
    Number("dissipation_normal", "lost: normal damping", about="energy"),
    Number("dissipation_tangential", "lost: tangential damping", about="energy"),
    Number("dissipation_sliding", "lost: sliding", about="energy"),
    Number("dissipation_target", "lost: target", about="energy"),
    Number("dissipation_contacts", "lost: all contacts", about="energy"),
    Number("energy_closure", "energy unaccounted", about="energy"),
    Number("sheet_thickness", "sheet thickness", group="sheet_thickness", about="sheet",
           err=None),
    Number("sheet_thickness_mass", "sheet thickness (mass)", group="sheet_thickness",
           about="sheet", err=None),
    Number("sheet_flux", "sheet mass flux", group="sheet_flux", about="sheet", err=None),
    Number("mu_eff_median", "mu_eff median", group="mu_eff"),
    Number("inertial_number_median", "inertial no. median", group="inertial_number"),
    Number("flux_balance", "mass flux out/in", section="simulation", err=None),
    Number("flux_in", "mass flux in", section="simulation", err=None),
    Number("engine_seconds", "engine seconds", section="simulation", err=None,
           tables=("sweep",), combine=False),
    Number("atom_steps", "atom-steps", section="simulation", err=None, tables=("sweep",),
           combine=False),
    Number("atom_steps_per_second", "atom-steps/s", section="simulation", err=None,
           tables=("sweep",), combine=False),
    Number("grains_steady_mean", "grains (steady)", section="simulation", err=None,
           tables=("sweep",), combine=False),
)

_BY_NAME = {n.name: n for n in NUMBERS}


def number(name: str) -> Number:
    """The registry's entry for ``name`` (a KeyError naming the known ones if none)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"{name!r}: not a headline number; one of "
                       + ", ".join(_BY_NAME)) from None


def in_table(table: str) -> tuple[Number, ...]:
    """The numbers ``table`` (one of :data:`TABLES`) carries, in the registry's order."""
    return tuple(n for n in NUMBERS if table in n.tables)


def as_float(value) -> float:
    """``value`` as a float; NaN for None or anything that is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def fmt(value, err=None, spec: str = ".3g", missing: str = "-") -> str:
    """A number for people: ``value +- err`` with the digits the error supports
    (:func:`format_error`), or without an error ``value`` in ``spec``; ``missing`` for
    None or NaN; a value that is not a number (a target kind) as it is."""
    if value is None:
        return missing
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return str(value)
    if not math.isfinite(value):
        return missing
    if err is None:
        return format(value, spec)
    return format_error(value, err)


def format_error(value, err) -> str:
    """``value +- err`` with the digits the error supports: two significant digits of
    the error, and the value rounded to the same decimal place.

    ``format_error(0.0131, 0.000316)`` is ``"0.01310 +- 0.00032"``; far from 1 the two
    share a power of ten: ``format_error(3.4e-6, 1.23e-7)`` is ``"(3.40 +- 0.12)e-06"``.
    Without a usable error (None, NaN, 0) the value gets three significant digits and the
    error reads ``n/a``.
    """
    if value is None or not math.isfinite(value):
        return "n/a" if value is None else f"{value}"
    if err is None or not math.isfinite(err) or err <= 0:
        return f"{value:.3g} +- n/a"
    place = math.floor(math.log10(err)) - 1  # decimal place of the error's second digit
    if round(err, -place) >= 10 ** (place + 2):  # 0.0996 rounds to 0.10: one place less
        place += 1
    err_r, value_r = round(err, -place), round(value, -place)
    top = math.floor(math.log10(max(abs(value_r), err_r)))
    if -3 <= top < 5:
        digits = max(0, -place)
        return f"{value_r:.{digits}f} +- {err_r:.{digits}f}"
    scale = 10.0 ** top
    digits = max(0, top - place)
    return f"({value_r / scale:.{digits}f} +- {err_r / scale:.{digits}f})e{top:+03d}"
