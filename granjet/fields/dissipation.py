"""Where the energy goes: the power each contact dissipates, by channel, from the engine's
own contact forces.

Given one instant's grain-grain contacts (the ids of the grains I and J, the normal force,
positive in repulsion, and the tangential force on I: LAMMPS's ``compute pair/local force
p1 p2`` and ``compute property/local patom1 patom2``, both ``cutoff radius``) and the
grains' velocities and spins, each contact's power follows. For the contact law of
granjet's decks (``pair granular hooke ... tangential linear_history ... damping
coeff_restitution``, :mod:`granjet.config.contact`):

* **normal damping** ``eta_n v_n^2``, with ``eta_n = 2 |ln e| / sqrt(pi^2 + ln^2 e)
  sqrt(m_eff k_n)`` and ``v_n`` the normal relative velocity (LAMMPS's damping model
  ``coeff_restitution`` for a Hookean normal force);
* **tangential work** ``-F_t . v_t``, ``v_t`` the relative velocity of the contact points
  (the grains' spins about their distances to the contact, ``r - delta/2``). It is split
  in two: the **tangential damping** of the sticking contacts, ``eta_t |v_t|^2``
  (``eta_t = xgammat eta_n``; a contact whose tangential force has reached the Coulomb
  bound ``mu |F_n|`` slides), and **sliding**, the rest of the tangential work. At one
  instant a sticking contact's work also loads or unloads its spring, but the springs
  store nothing on average in a steady state: what a spring loses at a slip (LAMMPS
  rescales it to the bound) is lost, and counted here as sliding, with the Coulomb
  work of the sliding contacts. (Split instant by instant instead, the sticking contacts'
  spring work swamps the rest: in one frame of the small jet +1.02 sliding against -0.83
  sticking, in engine units.)
* **target**: the normal damping of the target's contacts, ``eta_w v_n^2`` with
  ``m_eff`` the grain's mass (a fixed wall), from its contact force and point; the
  target has no tangential force.

The instants must be many: a jet's grains below the feed touch briefly (30-70 pairs at
an instant among ~1150 grains in the small jet) and the powers are heavy-tailed, so the
dump frames (0.1 D_tar/U0 apart) are far too few; :mod:`granjet.engines.contact_probe`
samples them at every step from the engine. Known answers (``tests/test_dissipation.py``):
an oblique two-disk collision with spin, sticking and sliding, and a disk on the target,
whose channels integrated over the collision give the kinetic energy lost; a jet of
elastic frictionless grains, which dissipates nothing; the small jet, whose contacts
dissipate what its control box's energy budget loses.
"""

from __future__ import annotations

import math
import numpy as np

from granjet.errors import InputFileError

#: the channels, in the order of their sums
CHANNELS = ("normal", "tangential", "sliding", "target")
#: a contact whose tangential force is within this fraction of the Coulomb bound slides.
#: LAMMPS caps it at the bound, but what pair/local reports of a sliding contact reads
#: below mu |F_n| by a constant fraction, measured on a two-disk collision at 1.3e-4
#: (355 steps a collision) and 1.7e-3 (25, the default): growing with the step, so 1 %
#: leaves room for 12.5 steps a collision. Misreading a contact moves its loss between
#: the tangential and sliding channels, never out of their sum.
SLIDING_TOLERANCE = 1e-2


def damping_factor(restitution: float) -> float:
    """``eta / sqrt(m_eff k_n)`` of LAMMPS's ``coeff_restitution`` damping, Hookean."""
    if restitution >= 1.0:
        return 0.0
    log_e = math.log(restitution)
    return -2.0 * log_e / math.sqrt(math.pi**2 + log_e**2)


def contact_powers(frame, contacts: dict, law) -> dict:
    """Each contact's dissipated power by channel, and where it is.

    Parameters
    ----------
    frame : :class:`granjet.fields.dumps.Frame`
        The frame at the contacts' step.
    contacts : dict
        ``{"step", "i", "j" (grain ids, int arrays), "fn" (M,), "ft" (M, 2)}``, each
        contact once.
    law : :class:`granjet.config.contact.Contact`
        The run's contact law (kn, restitution, friction, xgammat).

    Returns
    -------
    dict
        ``point`` (M, 2): the contact points (the grain-grain contacts, then the target's);
        one array (M,) per channel of :data:`CHANNELS` (zero where the channel does not
        apply), and ``work_tangential`` (M,): ``-F_t . v_t`` of every grain-grain
        contact (``tangential + sliding``).
    """
    ids = frame.ids
    ii, jj = np.searchsorted(ids, contacts["i"]), np.searchsorted(ids, contacts["j"])
    n_ids = len(ids)
    for k, name in ((ii, "i"), (jj, "j")):
        bad = (k >= n_ids) | (ids[np.minimum(k, n_ids - 1)] != contacts[name])
        if bad.any():
            raise InputFileError(
                f"contacts at step {contacts['step']}: grain {int(contacts[name][bad][0])} "
                f"is not in the frame's dump")
    d = frame.pos[ii] - frame.pos[jj]
    dist = np.hypot(d[:, 0], d[:, 1])
    n = d / dist[:, None]
    ri, rj = frame.radius[ii], frame.radius[jj]
    half_overlap = 0.5 * (ri + rj - dist)
    ai, aj = ri - half_overlap, rj - half_overlap   # centre to contact point
    vr = frame.vel[ii] - frame.vel[jj]
    vn = np.sum(vr * n, axis=1)
    spin = ai * frame.omega[ii] + aj * frame.omega[jj]
    # v_t = v_r - v_n n - (a_i w_i + a_j w_j) z x n, with z x n = (-n_y, n_x)
    vt = vr - vn[:, None] * n - spin[:, None] * np.column_stack([-n[:, 1], n[:, 0]])
    mi, mj = frame.mass[ii], frame.mass[jj]
    factor = damping_factor(law.restitution)
    eta = factor * np.sqrt(law.kn * mi * mj / (mi + mj))
    ft = contacts["ft"]
    work = -np.sum(ft * vt, axis=1)
    sliding = np.hypot(ft[:, 0], ft[:, 1]) >= (1.0 - SLIDING_TOLERANCE) * law.friction \
        * np.abs(contacts["fn"])
    sliding &= law.friction > 0.0
    damping = np.where(sliding, 0.0, law.xgammat * eta * np.sum(vt * vt, axis=1))
    pair = {"normal": eta * vn * vn, "tangential": damping, "sliding": work - damping}
    point = frame.pos[jj] + (aj[:, None]) * n
    # the target: grains with a contact (moving ones: a stuck grain is frozen)
    if frame.has_wall and frame.wall_point is not None:
        touching = np.flatnonzero(np.any(frame.wall_force != 0.0, axis=1) & (frame.types != 2))
    else:
        touching = np.zeros(0, dtype=np.int64)
    b = frame.pos[touching] - frame.wall_point[touching] if touching.size else np.zeros((0, 2))
    nw = b / np.maximum(np.hypot(b[:, 0], b[:, 1]), 1e-300)[:, None]
    vw = np.sum(frame.vel[touching] * nw, axis=1)
    target = factor * np.sqrt(law.kn * frame.mass[touching]) * vw * vw
    m, w = len(work), len(touching)
    out = {c: np.concatenate([pair.get(c, np.zeros(m)), np.zeros(w)]) for c in CHANNELS[:3]}
    out["target"] = np.concatenate([np.zeros(m), target])
    out["work_tangential"] = np.concatenate([work, np.zeros(w)])
    out["point"] = np.concatenate([point, frame.wall_point[touching] if w else
                                   np.zeros((0, 2))])
    return out
