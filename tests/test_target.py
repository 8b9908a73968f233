"""The target's load: the wall term of the grain stress, the pressure profile, the
momentum balance, and the contact law's restitution, on inputs with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from granjet import config
from granjet.deck import render as decks
from granjet.fields.dumps import read_frame, wall_virial
from granjet.euler import JetImpact
from granjet.fields.target import momentum_balance, strip_edges, target_profile, window_means
from granjet.config.contact import contact


# -- the wall term of a grain's stress ---------------------------------------------------

def _lammps(lammps_available):
    from granjet.runtime.lammps import open_lammps

    return open_lammps(("-log", "none", "-screen", "none", "-nocite"))


def _resting_stack(tmp_path, n, force, with_wall_columns=True):
    """A column of n grains at rest on the target's centre, the top one pushed down by
    ``force``, in the deck's own contact law and target; returns the dumped Frame."""
    cfg = config.load(None)
    deck = decks.lammps_deck(cfg)
    lmp = _lammps(True)
    import os

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        (tmp_path / "dumps").mkdir()
        for line in deck.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                lmp.command(line)
        d = (1.0, 0.9, 1.15, 0.85, 1.05)[:n]
        y = 0.5 * d[0]
        for k in range(n):
            if k:
                y += 0.5 * (d[k - 1] + d[k])
            lmp.command(f"create_atoms 1 single 0.0 {y} 0.0 units box")
            lmp.command(f"set atom {k + 1} diameter {d[k]}")
        lmp.command("set group all density/disc 1.0")
        lmp.command("group mobile type 1")
        for renew in decks.RENEW_GROUPS:  # as the driver does before every chunk
            lmp.command(renew)
        lmp.command(f"group top id {n}")
        lmp.command(f"fix push top addforce 0.0 {-force} 0.0")
        lmp.command("fix calm all viscous 5.0")
        lmp.command("unfix plane")
        lmp.command("fix plane all enforce2d")
        lmp.command("undump frames")
        lmp.command("run 40000")
        cols = ("id type radius mass x y vx vy omegaz c_sa[1] c_sa[2] c_sa[4]"
                + (" f_target[2] f_target[3] f_target[5] f_target[6]" if with_wall_columns
                   else ""))
        names = ("colname c_sa[1] sxx colname c_sa[2] syy colname c_sa[4] sxy"
                 + (" colname f_target[2] wfx colname f_target[3] wfy colname f_target[5] wcx"
                    " colname f_target[6] wcy" if with_wall_columns else ""))
        lmp.command(f"write_dump all custom stack.txt {cols} modify {names} sort id "
                    "format float %.15g")
    finally:
        os.chdir(cwd)
        lmp.close()
    return read_frame(tmp_path / "stack.txt", reader="numpy", step=40000)


@pytest.mark.lammps
@pytest.mark.parametrize("n", [1, 3])
def test_wall_contact_closes_the_virial_sum_rule(tmp_path, lammps_available, n):
    """A static column of grains on the target, pushed down by F at its top grain: the
    total virial is -F y_top (each contact carries F over its branch vectors, which add up
    from the target surface to the top centre). Without the target's term it misses
    -F y_1, the first grain's share: half of its stress for a single grain."""
    force = 20.0
    frame = _resting_stack(tmp_path, n, force)
    assert frame.has_wall
    y_top = frame.pos[-1, 1]
    total = frame.virial[:, 1].sum()
    # static to the damping's residue: velocities ~1e-9 U0 after 40000 steps of a
    # viscous time 0.2 d/U0, so the sum rule holds to round-off in the dump (%.15g)
    assert total == pytest.approx(-force * y_top, rel=1e-6)
    assert frame.wall_force[0, 1] == pytest.approx(force, rel=1e-6)
    pair_only = total - wall_virial(frame.pos, frame.wall_force,
                                    np.column_stack([frame.pos[:, 0], np.zeros(n)]))[:, 1].sum()
    assert pair_only == pytest.approx(-force * (y_top - frame.pos[0, 1]), rel=1e-6)


def test_wall_virial_is_minus_branch_times_force():
    pos = np.array([[1.0, 0.5], [2.0, 3.0]])
    force = np.array([[0.0, 10.0], [0.0, 0.0]])   # the second grain touches nothing
    point = np.array([[1.0, 0.0], [0.0, 0.0]])
    w = wall_virial(pos, force, point)
    np.testing.assert_allclose(w, [[0.0, -5.0, 0.0], [0.0, 0.0, 0.0]])


# -- the pressure profile ------------------------------------------------------------------

def test_profile_of_a_known_load():
    """A known load in strips (chunk means, as the deck writes target.csv): the window's
    chunks give back its pressure and force exactly, the two halves folded together."""
    D, h, rho = 20.0, 2.5, 0.8
    edges = strip_edges(D, h, folded=False)
    x = 0.5 * (edges[1:] + edges[:-1])
    length = np.diff(edges)
    p_true = 1.0 - (x / (D / 2)) ** 2
    steps = np.arange(0, 1100, 100)
    force = np.tile(rho * p_true * length, (len(steps), 1))
    force[steps <= 500] *= 7.0  # the transient: outside the window, must not count
    r = target_profile({"step": steps, "force": force}, edges, 500, 1000, blocks=2,
                       rho_jet=rho, folded=True)
    assert r.available and r.chunks == 5
    np.testing.assert_allclose(r.x, x[x > 0])
    np.testing.assert_allclose(r.pressure, p_true[x > 0], rtol=1e-12)
    assert r.force == pytest.approx(rho * (p_true * length).sum(), rel=1e-12)
    assert r.force_err == 0.0
    assert r.centre_pressure == pytest.approx(p_true[x > 0][0])


def test_strips_follow_the_field_grid():
    np.testing.assert_allclose(strip_edges(20.0, 2.5), np.arange(0, 10.01, 2.5))
    # the last strip is cut at the target's edge, as LAMMPS's bin/1d with bound does
    np.testing.assert_allclose(strip_edges(12.0, 2.5, folded=False),
                               [-6, -5, -2.5, 0, 2.5, 5, 6])


def test_no_chunk_in_the_window_says_so():
    r = target_profile({"step": np.array([100]), "force": np.ones((1, 8))},
                       strip_edges(20.0, 2.5, folded=False), 500, 1000, blocks=2)
    assert not r.available


# -- the momentum balance ----------------------------------------------------------------

@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_euler_closes_the_momentum_balance(ratio):
    """The exact solution's plate force is its momentum flux in minus out: rho U0^2 D_jet
    (1 - cos Psi0), Mdot_out = Mdot_in, v_exit = U0, no feed load."""
    jet = JetImpact(ratio)
    rho, D = 0.84, 20.0
    force = jet.plate_force() * rho * D
    b = momentum_balance(target_force=force, feed_force=0.0, flux_in=1.0, flux_out=1.0,
                         exit_speed=1.0, psi0=jet.ejecta_angle, jet_density=rho, jet_width=D)
    assert abs(b["momentum_closure"]) < 1e-12
    assert b["feed_load_fraction"] == 0.0
    # a feed that pushes the flow down adds to what the target must hold
    b2 = momentum_balance(target_force=force, feed_force=0.1 * rho * D, flux_in=1.0,
                          flux_out=1.0, exit_speed=1.0, psi0=jet.ejecta_angle,
                          jet_density=rho, jet_width=D)
    assert b2["momentum_closure"] < 0


def test_window_means_use_the_chunks_inside_the_window():
    ledger = {"step": np.arange(0, 1100, 100), "target_force": np.arange(11.0),
              "feed_force": np.zeros(11)}
    m = window_means(ledger, 500, 1000, ("target_force", "feed_force"), blocks=5)
    # the chunks ending at 600..1000 lie inside (500, 1000]
    assert m["target_force"] == pytest.approx(8.0)
    assert m["feed_force"] == 0.0


# -- the contact law -------------------------------------------------------------------------

@pytest.mark.lammps
def test_binary_restitution_is_the_configured_one(lammps_available):
    """Head-on collisions in the deck's contact law, lightest and heaviest pairs: the
    restitution is 0.9 up to the time step's discretisation. Contacts begin and end between
    steps; at 25 steps per collision of the lightest pair this was measured to move e by
    -0.005..+0.0015 (0.8/1.2 pair: 0.8954; wall, d = 0.8: 0.9015) and it shrinks with the
    step (+-0.001 at dt/4), so +-0.006 is the discretisation bound, not a fudge."""
    cfg = config.load(None)
    c = contact(cfg)
    for d1, d2 in ((0.8, 0.8), (1.2, 1.2), (0.8, 1.2)):
        e = _collide(c, d1, d2)
        assert abs(e - cfg.grains.restitution) < 0.006, (d1, d2, e)


def _collide(c, d1, d2):
    from granjet.runtime.lammps import open_lammps

    lmp = open_lammps(("-log", "none", "-screen", "none", "-nocite"))
    try:
        for line in f"""units lj
dimension 2
atom_style sphere
atom_modify map array
boundary f f p
newton off
comm_modify vel yes
region box block -10 10 -10 10 -0.5 0.5 units box
create_box 1 box
create_atoms 1 single 0 {0.5 * d1 + 0.001} 0
create_atoms 1 single 0 {-0.5 * d2 - 0.001} 0
set atom 1 diameter {d1}
set atom 2 diameter {d2}
set group all density/disc 1.0
pair_style granular
pair_coeff * * hooke {c.kn} {c.restitution} tangential linear_history {c.kt} {c.xgammat} {c.friction} damping coeff_restitution
fix integrate all nve/sphere disc
fix plane all enforce2d
neighbor {c.skin} bin
neigh_modify delay 0 every 1 check yes
timestep {c.dt}
group a id 1
velocity a set 0 -1 0 units box
run {int(3 * c.collision_time / c.dt) + 200}""".splitlines():
            lmp.command(line)
        v = np.array(lmp.numpy.extract_atom("v"))[:2, 1]
    finally:
        lmp.close()
    return float(abs(v[0] - v[1]))  # separation speed over the approach speed, 1 U0
