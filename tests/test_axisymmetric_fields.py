"""The round jet's estimators (granjet.fields.axisym) on synthetic grains whose fields are
known: uniform and stagnation flows, a shear, a known agitation and stress, a cone of
grains at a known angle. Also the setting jet.geometry and the spheres' contact law.
No engine; about 3 s."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granjet import config
from granjet.config.contact import contact
from granjet.errors import ConfigError
from granjet.fields import axisym

#: a cylinder of points: radius, height, and grains per d^3 (enough for 1 % bin noise)
R, H, DENSITY = 6.0, 6.0, 400.0


def _points(rng, radius=R, height=H, density=DENSITY):
    """Uniform points in the cylinder r < radius, 0 < y < height."""
    n = int(density * math.pi * radius**2 * height)
    r = radius * np.sqrt(rng.uniform(0, 1, n))
    th = rng.uniform(0, 2 * math.pi, n)
    return np.column_stack([r * np.cos(th), rng.uniform(0, height, n), r * np.sin(th)])


def _velocity(pos, ur_of, uy_of):
    """Cartesian velocities of the meridian field (u_r(r, y), u_y(r, y)), no swirl."""
    x, y, z = pos.T
    r = np.hypot(x, z)
    ur, uy = ur_of(r, y), uy_of(r, y)
    return np.column_stack([ur * x / r, uy, ur * z / r])


def _fields(pos, vel, *, virial=None, radius=0.1, two_pass=True, bin_size=1.0):
    grid = axisym.Grid.make(R, 0.0, H, bin_size)
    mass = np.ones(len(pos))
    rad = np.full(len(pos), radius)
    sums = axisym.frame_sums(grid, pos, vel, mass, rad, virial)
    if two_pass:
        mean = axisym.mean_field(grid, sums[2] / sums[1], sums[4] / sums[1])
        k = axisym.SUMS.index("mdv2")
        sums[k] = axisym.frame_sums(grid, pos, vel, mass, rad, mean_field=mean)[k]
    return grid, axisym.fields_from_sums(grid, sums, 1, rho_jet=DENSITY, min_samples=20,
                                         target_width=1.0)


def _interior(grid, f):
    """Bins off the grid's outer rows and columns (one-sided differences there)."""
    ny, nr = grid.shape
    inner = np.zeros((ny, nr), bool)
    inner[1:-1, 1:-1] = True
    return inner & f["valid"]


def test_annulus_volumes_fill_the_cylinder():
    grid = axisym.Grid.make(R, 0.0, H, 0.75)
    assert grid.volumes.sum() == pytest.approx(math.pi * R**2 * H, rel=1e-12)


def test_uniform_flow_has_its_velocity_packing_and_no_divergence():
    rng = np.random.default_rng(1)
    pos = _points(rng)
    vel = np.tile([0.0, -1.0, 0.0], (len(pos), 1))
    grid, f = _fields(pos, vel)
    v = f["valid"]
    assert np.allclose(f["u_y"][v], -1.0) and np.allclose(f["u_r"][v], 0.0, atol=1e-12)
    # packing: DENSITY grains of volume 4/3 pi 0.1^3 per d^3; Poisson noise of >= 300
    # samples a bin (the smallest, innermost annulus) is < 6 %, 4 sigma = 23 %: the mean
    # over bins is good to 1 %
    expected = DENSITY * 4 / 3 * math.pi * 0.1**3
    assert np.nanmean(f["packing_fraction"][v]) == pytest.approx(expected, rel=0.01)
    assert np.nanmax(np.abs(f["packing_fraction"][v] / expected - 1)) < 0.25
    assert np.nanmax(np.abs(f["divergence"][v])) < 1e-12  # a uniform field, exactly
    assert np.nanmax(f["temperature"][v]) < 1e-20


def test_stagnation_flow_is_divergence_free_and_irrotational():
    # u_r = a r, u_y = -2 a y: incompressible and irrotational; the estimator's centred
    # differences are exact for a linear field, so only the bins at the grid's edges differ
    a = 0.3
    rng = np.random.default_rng(2)
    pos = _points(rng)
    vel = _velocity(pos, lambda r, y: a * r, lambda r, y: -2 * a * y)
    grid, f = _fields(pos, vel)
    inner = _interior(grid, f)
    # the bin means of a field linear in r over an annulus are its value at the
    # mass-weighted radius, off the centre by dr^2/(12 r): 0.3 x 1/(12 x 1.5) = 2 % of
    # a at the second ring, the divergence's error from that is below 0.02 a; and the
    # samples' mean radius in a bin scatters by dr/sqrt(12 N) = 0.017 d at N = 300, so
    # du_r/dy between two bins by 0.024 a (1 sigma): both within 0.05 a
    assert np.nanmax(np.abs(f["divergence"][inner])) < 0.05 * a
    assert np.nanmax(np.abs(f["vorticity"][inner])) < 0.05 * a
    assert np.allclose(f["u_y"][inner], -2 * a * grid.y[:, None].repeat(grid.shape[1], 1)[inner],
                       rtol=0.01)


def test_radial_expansion_has_its_divergence_and_a_shear_its_vorticity():
    a, b = 0.2, 0.1
    rng = np.random.default_rng(3)
    pos = _points(rng)
    grid, f = _fields(pos, _velocity(pos, lambda r, y: a * r, lambda r, y: 0 * y))
    inner = _interior(grid, f)
    # (1/r) d(r a r)/dr = 2 a, to the bin-mean offset above (< 2 %)
    assert np.nanmedian(f["divergence"][inner]) == pytest.approx(2 * a, rel=0.02)
    grid, f = _fields(pos, _velocity(pos, lambda r, y: b * y, lambda r, y: 0 * y))
    inner = _interior(grid, f)
    # (the samples' mean height in a bin scatters as their mean radius does, above)
    assert np.nanmedian(f["vorticity"][inner]) == pytest.approx(b, rel=0.01)


def test_agitation_about_a_sheared_mean_is_its_temperature():
    # a mean shear u_y = g r, plus Gaussian velocities of std s in each direction: T_G is
    # rho s^2 over rho_jet = s^2 (rho = rho_jet here); about the bin's single mean the
    # shear would add (g dr)^2 / 12 / 3 = 0.03 s^2 at g = 1, dr = 1, s = 1, which the
    # interpolated mean field removes. Sampling error of s^2 over the ~6e4 samples of
    # the 16 interior bins: 0.6 %.
    s, g = 1.0, 1.0
    rng = np.random.default_rng(4)
    pos = _points(rng)
    vel = _velocity(pos, lambda r, y: 0 * r, lambda r, y: g * r) + rng.normal(0, s, pos.shape)
    grid, f = _fields(pos, vel)
    inner = _interior(grid, f)
    assert np.nanmean(f["temperature"][inner]) == pytest.approx(s**2, rel=0.02)


def test_pressure_is_minus_the_virial_trace_over_three_volumes():
    rng = np.random.default_rng(5)
    pos = _points(rng)
    vel = np.zeros_like(pos)
    p0 = 0.7
    # each grain carries -3 p0 / DENSITY of trace (pressure x volume): p = p0 * rho_jet
    # after the division by rho_jet = DENSITY, i.e. p0 / DENSITY * DENSITY / DENSITY
    trace = np.full(len(pos), -3.0 * p0 / DENSITY) * DENSITY
    grid, f = _fields(pos, vel, virial=trace, two_pass=False)
    v = f["valid"]
    # Poisson noise of the grain count per bin: the mean over bins to 1 %
    assert np.nanmean(f["pressure"][v]) == pytest.approx(p0, rel=0.01)


def _cone_sheet(psi0, spread=0.0, rays=1, spacing=12.0 / 4000, length=12.0, speed=0.8,
                noise=0.05, seed=6):
    """A conical sheet leaving the disk's edge (R = 3, D_jet = 6): straight rays in the
    meridian plane at angles psi0 -+ spread from the downward axis (one ray at psi0 by
    default), the faster the steeper (u = speed (1 - 0.01 (psi - psi_lo))), grains evenly
    spaced along each ray from 0.5 d to ``length`` (a random phase a ray) at random
    azimuths, with ``noise`` on each velocity component: a steady sheet, each ray carrying
    the same grains per unit length (its mass flux, summed over azimuths, is that times
    u); and the jet above the disk, which the rules must ignore. Returns (pos, vel,
    R_disk, D_jet, the exact flux angle in deg, the exact flux speed), the last two of
    the noiseless sheet."""
    rng = np.random.default_rng(seed)
    R_disk, D_jet = 3.0, 6.0
    pos, vel, fr, fy, mdot = [], [], 0.0, 0.0, 0.0
    for psi_deg in np.linspace(psi0 - spread, psi0 + spread, rays):
        a, u = math.radians(psi_deg), speed * (1.0 - 0.01 * (psi_deg - psi0 + spread))
        s = np.arange(0.5 + rng.uniform(0, spacing), length, spacing)
        th = rng.uniform(0, 2 * math.pi, s.size)
        r, y = R_disk + s * math.sin(a), -s * math.cos(a) - 0.01
        pos.append(np.column_stack([r * np.cos(th), y, r * np.sin(th)]))
        ur, uy = u * math.sin(a), -u * math.cos(a)
        vel.append(np.column_stack([ur * np.cos(th), np.full(s.size, uy), ur * np.sin(th)]))
        mdot, fr, fy = mdot + u, fr + u * u * math.sin(a), fy - u * u * math.cos(a)
    pos, vel = np.vstack(pos), np.vstack(vel)
    vel += rng.normal(0, noise, vel.shape)
    jet = np.column_stack([rng.uniform(-2, 2, 500), rng.uniform(0, 5, 500),
                           rng.uniform(-2, 2, 500)])
    pos, vel = np.vstack([pos, jet]), np.vstack([vel, np.tile([0, -1.0, 0], (500, 1))])
    return pos, vel, R_disk, D_jet, math.degrees(math.atan2(fr, -fy)), math.hypot(fr, fy) / mdot


@pytest.mark.parametrize("psi0", [25.0, 50.0, 70.0])
def test_a_cone_of_grains_has_its_angle(psi0):
    # grains on a conical sheet leaving the disk's edge at psi0 from the downward axis,
    # at speed 0.8 with 0.05 of noise: the mass-weighted direction is psi0 to within the
    # noise over sqrt(n): 0.05 / 0.8 / sqrt(4000) rad = 0.06 deg
    pos, vel, R_disk, D_jet, _, _ = _cone_sheet(psi0)
    sums = [axisym.cone_sums(pos[k::4], vel[k::4], np.ones(len(pos[k::4])), 2 * R_disk,
                             D_jet) for k in range(4)]
    cone = axisym.cone_from_blocks(sums)
    assert cone.psi0_deg == pytest.approx(psi0, abs=0.3)
    assert cone.exit_speed == pytest.approx(0.8, abs=0.01)
    assert 0 < cone.psi0_err_deg < 0.5


@pytest.mark.parametrize("psi_mid,surfaces", [(30.0, ((8.0, 4.0), (12.0, 8.0))),
                                               (60.0, ((6.0, 8.0), (9.0, 12.0)))])
def test_the_momentum_flux_angle_is_the_sheets_through_any_closed_surface(psi_mid,
                                                                          surfaces):
    """Psi0 by the momentum flux out of a closed surface of revolution (the planar rule in
    the meridian plane) is the fanning sheet's exact flux angle and speed through two
    different surfaces (radius, depth), while the cone (region) rule, which weights a
    grain by its time in a region, moves with the region. The surfaces are crossed by the
    whole fan more than a strip's half width (1 d) from their corner: the strips stop at a
    face's extent (granjet.fields.budget.strips, the planar rule's, kept), so a ray
    crossing within 1 d of the corner loses part of its count (9 % for a ray at 60 deg
    crossing 0.4 d from it)."""
    from granjet.fields.ejecta import angle_from_sums, speed_from_sums

    # a fan of 11 rays over psi_mid -+ 10 deg, 4000 grains a ray over 40 d, no noise
    pos, vel, R, D_jet, psi_exact, speed_exact = _cone_sheet(
        psi_mid, spread=10.0, rays=11, spacing=0.01, length=40.0, speed=1.0, noise=0.0)
    n = len(pos)
    mass, types, virial = np.ones(n), np.ones(n, int), np.zeros((n, 6))
    flux, region = [], []
    for half, depth in surfaces:
        s = axisym.flux_sums(pos, vel, mass, types, virial, half, depth, 12.0).sum(axis=0)
        flux.append((math.degrees(angle_from_sums(s)), speed_from_sums(s)))
        r = np.hypot(pos[:, 0], pos[:, 2])
        inside = (r < half) & (pos[:, 1] > -depth)
        region.append(axisym.cone_angle(axisym.cone_sums(
            pos[inside], vel[inside], mass[inside], 2 * R, D_jet))[0])
    print(f"psi exact {psi_exact:.3f}; flux {flux}; region {region}")
    for psi, speed in flux:
        # the strip count's discreteness: a spacing of 0.01 d in a 2 d strip, 0.5 % a ray
        # (the planar fan's test, tests/test_ejecta.py)
        assert psi == pytest.approx(psi_exact, abs=0.05)
        assert speed == pytest.approx(speed_exact, rel=5e-3)
    assert abs(region[1] - region[0]) > 1.0  # the region rule moves with the region


def test_the_meridian_virial_is_the_cylindrical_components():
    # a virial given in the meridian frame (S_rr, S_tt, S_yy, S_ry; no swirl: S_rt = S_ty
    # = 0) of grains at several azimuths, turned into LAMMPS's Cartesian (xx, yy, zz, xy,
    # xz, yz), comes back as (S_rr, S_yy, S_ry): rounding only
    rng = np.random.default_rng(8)
    th = rng.uniform(0, 2 * math.pi, 50)
    rr, tt, yy, ry = rng.normal(size=(4, 50))
    c, s = np.cos(th), np.sin(th)
    pos = np.column_stack([2 * c, rng.normal(size=50), 2 * s])
    xx, zz, xz = c * c * rr + s * s * tt, s * s * rr + c * c * tt, c * s * (rr - tt)
    virial = np.column_stack([xx, yy, zz, c * ry, xz, s * ry])
    np.testing.assert_allclose(axisym.meridian_virial(pos, virial),
                               np.column_stack([rr, yy, ry]), atol=1e-12)


def test_noise_floor_field_has_no_signal():
    rng = np.random.default_rng(7)
    signal = np.full((5, 5), 3.0)
    blocks = [signal + rng.normal(0, 0.1, (5, 5)) for _ in range(4)]
    floor = axisym.noise_floor_field(blocks)
    # std of a balanced +-1 sum of 4 deviations / 4: 0.1 / 2 (the blocks' mean's noise)
    assert abs(floor.mean()) < 0.05 and 0.02 < floor.std() < 0.1


# -- the setting and the contact law ------------------------------------------------------

def test_geometry_setting_is_validated_and_planar_configs_do_not_record_it():
    cfg = config.load("small")
    assert cfg.jet.geometry == "planar" and not cfg.axisymmetric
    assert "geometry" not in cfg.to_toml()  # planar records are as before the setting
    with pytest.raises(ConfigError) as exc:
        cfg.replace(**{"jet.geometry": "round"})
    msg = str(exc.value)
    assert "jet.geometry = 'round'" in msg and "'planar', 'axisymmetric'" in msg
    round_ = cfg.replace(**{"jet.geometry": "axisymmetric"})
    assert round_.axisymmetric and 'geometry = "axisymmetric"' in round_.to_toml()
    for key, value in (("output.fields", "insitu"), ("jet.packing_fraction", 0.8)):
        with pytest.raises(ConfigError, match=f"{key} = .*jet.geometry = 'axisymmetric'"):
            round_.replace(**{key: value})
    # LIGGGHTS runs the round jet too (tests/test_liggghts.py), with its own limits
    assert round_.replace(**{"run.engine": "liggghts"}).run.engine == "liggghts"


def test_spheres_weigh_and_stiffen_as_spheres():
    planar = config.load("small")
    law2, law3 = contact(planar), contact(planar.replace(**{"jet.geometry": "axisymmetric"}))
    # the heaviest sphere (d = 1.2) is 4/3 pi 0.6^3; kn from it and the same overlap
    assert law3.mass_max == pytest.approx(4 / 3 * math.pi * 0.6**3, rel=1e-12)
    assert law3.kn == pytest.approx(law3.mass_max / 0.005**2, rel=1e-12)
    assert law3.kt == pytest.approx(law3.kn * 2 / 7, rel=1e-12)
    assert law2.kt == law2.kn / 3.0  # the disks' law is unchanged, to the bit


def test_sphere_pieces_keep_their_z_and_the_cylinder_its_surface(tmp_path):
    from granjet.packing import pieces, write_lammps_data
    from granjet.packing.spheres import SpherePacking, cylinder

    rng = np.random.default_rng(8)
    n, w, length = 600, 6.0, 12.0
    cell = SpherePacking(width=w, length=length, polydispersity=0.2, seed=1,
                         x=rng.uniform(-3, 3, n), y=rng.uniform(0, length, n),
                         z=rng.uniform(-3, 3, n), diameter=rng.uniform(0.8, 1.2, n))
    jet = cylinder(cell)
    r = np.hypot(jet.x, jet.z)
    # cut by centres: pi/4 of the cell's spheres, to their count's Poisson noise (4 %)
    assert r.max() < 3.0 and jet.n == pytest.approx(n * math.pi / 4, rel=0.12)
    assert jet.packing_fraction == pytest.approx(cell.packing_fraction, rel=0.12)
    parts = pieces(jet, 6.0)
    assert [type(p) for p in parts] == [SpherePacking] * 2 and all(p.cylinder for p in parts)
    assert sum(p.n for p in parts) == jet.n
    assert np.sort(np.concatenate([p.z for p in parts])).tolist() == np.sort(jet.z).tolist()
    write_lammps_data(parts[0], tmp_path / "tile.data")
    rows = [line.split() for line in (tmp_path / "tile.data").read_text().splitlines()
            if len(line.split()) == 7 and line.split()[0].isdigit()]
    assert len(rows) == parts[0].n
    assert sorted(float(row[6]) for row in rows) == sorted(parts[0].z.tolist())
