"""Where the energy goes: the power each contact dissipates, by channel, from the engine's
own contact forces.

At every frame step LAMMPS writes, beside the grains' dump, the frame's grain-grain
contacts (``dumps/contacts.<step>.txt``, from ``compute pair/local`` and ``compute
property/local`` with ``cutoff radius``): the ids of the two grains I and J, the normal
force (positive in repulsion) and the tangential force on I. With the grains' velocities
and spins from the frame's dump, each contact's power follows. For the contact law of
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
  ``m_eff`` the grain's mass (a fixed wall), from the dump's wall columns; the target has
  no tangential force.

Summed over the contacts inside the control box of :mod:`granjet.fields.budget` this is
the dissipation the box's energy budget measures from its sides (their difference over
the inflow is the **energy closure**). Known answers (``tests/test_dissipation.py``): an
oblique two-disk collision with spin, sticking and sliding, and a disk on the target,
whose channels integrated over the collision give the kinetic energy lost; a jet of
elastic frictionless grains, which dissipates nothing.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from granjet.errors import InputFileError
from granjet.fields.budget import control_box, numbers_of
from granjet.fields.coarse import FrameAnalysis, Results, block_error

#: the channels, in the order of their sums
CHANNELS = ("normal", "tangential", "sliding", "target")
#: a contact whose tangential force is within this fraction of the Coulomb bound slides.
#: LAMMPS caps it at the bound, but what pair/local reports of a sliding contact reads
#: below mu |F_n| by a constant fraction, measured on a two-disk collision at 1.3e-4
#: (355 steps a collision) and 1.7e-3 (25, the default): growing with the step, so 1 %
#: leaves room for 12.5 steps a collision. Misreading a contact moves its loss between
#: the tangential and sliding channels, never out of their sum.
SLIDING_TOLERANCE = 1e-2
#: the contacts' columns in ``contacts.<step>.txt``
CONTACT_COLUMNS = ("i", "j", "fn", "ftx", "fty")


def contacts_path(dump_dir, step: int) -> Path:
    """The contacts file of the frame at ``step``."""
    return Path(dump_dir) / f"contacts.{int(step)}.txt"


def read_contacts(path) -> dict:
    """A contacts file: ``{"step", "i", "j" (int arrays), "fn", "ft" (N, 2)}``, each
    contact once (a pair split over two MPI ranks may be written by both).

    Raises
    ------
    InputFileError
        If the file is missing, truncated or lacks a column.
    """
    path = Path(path)
    where = f"contacts file {path}"
    if not path.is_file():
        raise InputFileError(f"{where}: not found")
    try:
        with open(path) as f:
            lines = [f.readline() for _ in range(9)]
            step, n = int(lines[1]), int(lines[3])
            names = lines[8].split()[2:]
            table = np.loadtxt(f, ndmin=2) if n else np.zeros((0, len(names)))
    except (ValueError, IndexError, OSError) as exc:
        raise InputFileError(f"{where}: truncated or malformed ({exc})") from None
    missing = [c for c in CONTACT_COLUMNS if c not in names]
    if missing:
        raise InputFileError(f"{where}: missing column(s) {', '.join(missing)}; it must "
                             f"hold {' '.join(CONTACT_COLUMNS)}")
    if table.shape[0] != n:
        raise InputFileError(f"{where}: {table.shape[0]} contacts, its header says {n}")
    col = {c: table[:, names.index(c)] for c in CONTACT_COLUMNS}
    i, j = col["i"].astype(np.int64), col["j"].astype(np.int64)
    key = np.minimum(i, j) * (1 << 32) + np.maximum(i, j)
    _, first = np.unique(key, return_index=True)
    first.sort()
    return {"step": step, "i": i[first], "j": j[first], "fn": col["fn"][first],
            "ft": np.column_stack([col["ftx"], col["fty"]])[first]}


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
        :func:`read_contacts`'s.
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


#: the sums per frame: the channels and the tangential work, inside the control box
SUMS = CHANNELS + ("work_tangential",)


class ContactDissipation(FrameAnalysis):
    """The power the contacts dissipate inside the control box, by channel (see the
    module), per block of frames.

    Parameters
    ----------
    frames : sequence of frames
        The dump frames; each frame's contacts file is read from ``dump_dir``.
    dump_dir : path
    law : :class:`granjet.config.contact.Contact`
    target_width, jet_width, box :
        As for :class:`granjet.fields.budget.ControlBudget`: the same control box.
    blocks : int

    Attributes
    ----------
    results.sums : ndarray, shape (blocks, len(SUMS))
        Per block, the box's power by channel summed over the block's frames (grain
        mass x U0^3 / d).
    results.frames_per_block : ndarray
    results.missing : int
        Frames without a contacts file (then no numbers: the run predates the contacts,
        or is a LIGGGHTS run).
    """

    def __init__(self, frames, dump_dir, law, target_width, jet_width, box, blocks: int = 4):
        super().__init__(frames, blocks)
        self.dump_dir = Path(dump_dir)
        self.law = law
        self.half_width, self.depth, self.top = control_box(target_width, jet_width, box)

    def _prepare(self):
        self._sums = np.zeros((self.n_blocks, len(SUMS)))
        self._missing = 0

    def _single_frame(self):
        f = self._frame
        path = contacts_path(self.dump_dir, f.step)
        if not path.exists():
            self._missing += 1
            return
        p = contact_powers(f, read_contacts(path), self.law)
        x, y = p["point"][:, 0], p["point"][:, 1]
        inside = (np.abs(x) <= self.half_width) & (y >= -self.depth) & (y <= self.top)
        self._sums[self._block] += [p[k][inside].sum() for k in SUMS]

    def _conclude(self):
        self._results = Results(sums=self._sums, frames_per_block=self.frames_per_block,
                                missing=self._missing)


def energy_numbers(dissipation: Results, budget: Results) -> dict:
    """The contacts' dissipation over the box's energy inflow, by channel, and the energy
    closure ``(in - out - dissipated) / in``, each with its block error; ``{}`` when a
    frame lacks its contacts.

    ``budget`` is :class:`~granjet.fields.budget.ControlBudget`'s results on the same
    frames and blocks.
    """
    if dissipation.missing:
        return {}
    frames = np.asarray(dissipation.frames_per_block)
    per_block = []
    for d, b, k in zip(dissipation.sums, budget.sums, frames):
        if k == 0:
            continue
        e = numbers_of(b, int(k))
        per_block.append((d / k, e))
    d_total = dissipation.sums.sum(axis=0) / frames.sum()
    e_total = numbers_of(budget.sums.sum(axis=0), int(frames.sum()))

    def fractions(d, e):
        e_in = e["inflow_energy"]
        row = {f"dissipation_{c}": d[SUMS.index(c)] / e_in for c in CHANNELS}
        row["dissipation_contacts"] = sum(row[f"dissipation_{c}"] for c in CHANNELS)
        row["dissipation_work_tangential"] = d[SUMS.index("work_tangential")] / e_in
        row["energy_closure"] = e["dissipation"] - row["dissipation_contacts"]
        return row

    out = fractions(d_total, e_total)
    blocks = [fractions(d, e) for d, e in per_block]
    for key in list(out):
        out[f"{key}_err"] = block_error([b[key] for b in blocks])
    return out
