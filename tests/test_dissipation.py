"""Where the energy goes (granjet.fields.dissipation, granjet.engines.contact_probe), on
inputs with a known answer: two-disk collisions and a disk on the target in the decks' own
contact law, whose channels integrated over the collision are the kinetic energy lost; a
real jet, whose contacts account for the box's energy budget; an elastic frictionless jet,
which loses nothing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granjet import config, rundir
from granjet.config.contact import contact
from granjet.engines.contact_probe import COMPUTES, engine_contacts, engine_frame
from granjet.fields.dissipation import CHANNELS, contact_powers, damping_factor
from granjet.fields.dumps import Frame


def _setup(c, wall: bool) -> str:
    """Two disks (or one and the target) about to collide, in the deck's contact law."""
    target = (f"region target block -5 5 -1 0 INF INF side out units box\n"
              f"fix target all wall/gran/region granular hooke {c.kn} {c.restitution} "
              "tangential linear_nohistory 0.0 0.0 damping coeff_restitution region target "
              "contacts\n") if wall else ""
    return f"""units lj
dimension 2
atom_style sphere
atom_modify map array
boundary f f p
newton off
comm_modify vel yes
region box block -10 10 -10 10 -0.5 0.5 units box
create_box 1 box
pair_style granular
pair_coeff * * hooke {c.kn} {c.restitution} tangential linear_history {c.kt} {c.xgammat} {c.friction} damping coeff_restitution
{target}fix integrate all nve/sphere disc
fix plane all enforce2d
neighbor {c.skin} bin
neigh_modify delay 0 every 1 check yes
timestep {c.dt}
""" + "\n".join(COMPUTES) + "\n"


def _kinetic(frame: Frame) -> float:
    return float(np.sum(0.5 * frame.mass * np.sum(frame.vel**2, axis=1))
                 + np.sum(0.25 * frame.mass * frame.radius**2 * frame.omega**2))


def _collide(c, atoms: str, wall: bool = False):
    """Integrate the channels step by step through a collision: (kinetic energy lost,
    {channel: energy})."""
    from granjet.runtime.lammps import open_lammps

    lmp = open_lammps(("-log", "none", "-screen", "none", "-nocite"))
    try:
        lmp.commands_string(_setup(c, wall) + atoms)
        lmp.command("run 0")
        before = _kinetic(engine_frame(lmp, 0, wall))
        lost = dict.fromkeys(CHANNELS, 0.0)
        for step in range(1, int(0.6 / c.dt)):  # 0.6 d at 1 U0: the gap, the collision
            lmp.command("run 1 pre no post no")
            p = contact_powers(engine_frame(lmp, step, wall), engine_contacts(lmp, step), c)
            for k in CHANNELS:
                lost[k] += c.dt * p[k].sum()
        after = _kinetic(engine_frame(lmp, step, wall))
    finally:
        lmp.close()
    return before - after, lost


def _pair(spin: float, offset: float) -> str:
    return f"""create_atoms 1 single -1.2 0 0
create_atoms 1 single 0 {offset} 0
set atom 1 diameter 0.9
set atom 2 diameter 1.15
set group all density/disc 1.0
velocity all set 0 0 0 units box
set atom 1 vx 1.0
set atom 1 omega 0 0 {spin}
"""


@pytest.mark.lammps
@pytest.mark.parametrize("spin, offset, slides", [(0.0, 0.0, False), (0.5, 0.3, False),
                                                  (-1.5, 0.5, True), (-8.0, 0.5, True)])
def test_two_disk_channels_sum_to_the_energy_lost(lammps_available, spin, offset, slides):
    """Head-on, oblique with a small spin (sticks), and spinning hard (slides): the channels
    integrated over the collision are the kinetic energy lost. The decks' contact law and
    time step (25 steps a collision of the lightest pair); summing the powers at whole
    steps, with the velocities of the step rather than of the half step LAMMPS's damping
    used, was measured to leave 0.03-0.3 % here (0.02 % at 1/7 of the step), so 1 % is
    the discretisation's bound. A wrong m_eff or damping factor, or the tangential force
    taken on the other grain, misses by far more (taking the spin about the radius
    rather than the contact distance r - delta/2 misses by 0.3 %: below this bound)."""
    c = contact(config.load(None))
    lost, channels = _collide(c, _pair(spin, offset))
    assert lost > 0
    assert sum(channels.values()) == pytest.approx(lost, rel=0.01), channels
    # the state decides the split: mostly sliding, or mostly sticking (a sticking contact
    # slides as it ends, where the normal force and with it the bound falls to zero)
    assert (channels["sliding"] > channels["tangential"]) == slides, channels
    assert channels["target"] == 0.0
    if offset == 0.0 and spin == 0.0:  # head-on, no spin: only normal damping
        assert channels["tangential"] + channels["sliding"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.lammps
def test_disk_on_the_target_loses_its_energy_to_the_target_channel(lammps_available):
    """A disk falling obliquely onto the target (no tangential force there): all it loses
    is the target's normal damping; its normal restitution is 0.9, so it loses
    1 - 0.9^2 = 19 % of its normal kinetic energy (the 1 % bound as above)."""
    c = contact(config.load(None))
    atoms = """create_atoms 1 single 0 0.52 0
set atom 1 diameter 1.0
set group all density/disc 1.0
velocity all set 0.3 -1.0 0 units box
"""
    lost, channels = _collide(c, atoms, wall=True)
    mass = math.pi * 0.25
    assert lost == pytest.approx(0.5 * mass * (1 - c.restitution**2), rel=0.02)
    assert channels["target"] == pytest.approx(lost, rel=0.01)
    assert channels["normal"] == channels["sliding"] == channels["tangential"] == 0.0


def test_damping_factor_is_lammps_coeff_restitution():
    """eta / sqrt(m_eff kn) = 2 |ln e| / sqrt(pi^2 + ln^2 e); 0 for an elastic contact."""
    assert damping_factor(1.0) == 0.0
    e = 0.9
    assert damping_factor(e) == pytest.approx(-2 * math.log(e) / math.hypot(math.pi, math.log(e)))


# -- a real jet ---------------------------------------------------------------------------

@pytest.mark.lammps
def test_a_jets_contacts_account_for_its_energy_budget(small_run):
    """The small jet, probed as ``granjet run`` does (1 D_tar/U0 after its end, a sample
    every collision time): its contacts dissipate what the box's energy budget (in - out
    through its sides) says is lost. Measured: 0.482 +- 0.025 of the inflow against 0.483
    +- 0.009 over 4 chunks at every step; the closure's own error bounds it, with 0.03 for
    the probe running after the window the budget averages and its jet not topped up.
    Most of the loss is Coulomb sliding, not viscous tangential damping."""
    _, s = small_run
    a = s["analysis"]
    assert a["energy_probe"]["span"] > 0.9 and a["energy_probe"]["samples"] > 500
    assert a["dissipation_contacts"] > 0.3  # the jet loses ~45 % of its energy
    assert abs(a["energy_closure"]) < 3 * a["energy_closure_err"] + 0.03, a["energy_closure"]
    assert a["dissipation_sliding"] > 5 * a["dissipation_tangential"] > 0
    assert a["dissipation_normal"] > 0 and a["dissipation_target"] >= 0
    # 1/2 Mdot U0^2 over rho_jet U0^3 D_jet: 1/2 for the jet at its packing and U0
    assert a["energy_in_kinetic"] == pytest.approx(0.5, rel=0.05)


@pytest.mark.lammps
def test_granjet_energy_probes_again_and_updates_the_summary(small_run, tmp_path, capsys):
    """``granjet energy DIR --chunks 1 --every 3``: a new probe, in energy_probe.json (with
    the config's seed) and the summary; the run's own files are left as they were; an
    --every longer than a chunk is refused by name."""
    import shutil

    from granjet.cli import main

    run_dir = tmp_path / "small"
    shutil.copytree(small_run[0], run_dir)
    before = {p.name: p.stat().st_mtime for p in (run_dir / "dumps").iterdir()}
    assert main(["energy", str(run_dir), "--chunks", "1", "--every", "3"]) == 0
    probe = json.loads((run_dir / "energy_probe.json").read_text())
    assert probe["chunks"] == 1 and probe["every"] == 3 and probe["seed"] == 7
    a = json.loads((run_dir / "summary.json").read_text())["analysis"]
    assert a["energy_probe"]["every"] == 3 and math.isfinite(a["energy_closure"])
    assert {p.name: p.stat().st_mtime for p in (run_dir / "dumps").iterdir()} == before
    assert main(["energy", str(run_dir), "--every", "100000"]) == 2
    # a span past the jet's tail (not topped up) is refused, naming the flag and the most
    assert main(["energy", str(run_dir), "--span", "50"]) == 2
    err = capsys.readouterr().err
    assert "--span = 50: must be in (0, " in err and "D_tar/U0" in err
    assert main(["energy", str(run_dir), "--span", "0.1"]) == 0
    probe = json.loads((run_dir / "energy_probe.json").read_text())
    assert probe["every"] == 25 and probe["span"] <= 0.1   # a sample a collision time


@pytest.mark.lammps
def test_a_run_killed_in_its_energy_probe_probes_when_resumed(small_run, tmp_path, capsys):
    """A kill during the probe leaves a complete run with neither the probe nor the
    analysis; ``granjet run --resume`` then probes (as the run would have) before it
    analyses: its channels are not lost. (Before 2026-12-18 the resumed run analysed
    without them: a 20 d study point stopped at its probe lost its dissipation.) The probe
    says how far it is, in a few lines (it was silent: 42 min at 80 d)."""
    import shutil

    from granjet.cli import main
    from granjet.engines import contact_probe

    run_dir = tmp_path / "small"
    shutil.copytree(small_run[0], run_dir)
    (run_dir / "energy_probe.json").unlink()
    summary = json.loads((run_dir / "summary.json").read_text())
    summary.pop("analysis")
    (run_dir / "summary.json").write_text(json.dumps(summary))
    assert main(["run", "--resume", str(run_dir)]) == 0
    probe = json.loads((run_dir / "energy_probe.json").read_text())
    info = rundir.read_run(run_dir)
    span = min(contact_probe.RUN_SPAN, contact_probe.max_span(info))
    assert probe["chunks"] == contact_probe.chunks_for(info, span) > 1
    assert probe["span"] == pytest.approx(span, rel=0.1)
    a = json.loads((run_dir / "summary.json").read_text())["analysis"]
    assert math.isfinite(a["energy_closure"]) and a["dissipation_contacts"] > 0.3
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "energy probe: chunk" in ln]
    assert 1 <= len(lines) <= contact_probe.PROGRESS_LINES
    assert f"chunk {probe['chunks']} of {probe['chunks']} (" in lines[-1]
    assert "min left)" in lines[-1]


@pytest.mark.lammps
def test_an_elastic_frictionless_jet_dissipates_nothing(tmp_path, lammps_available):
    """Restitution 1 and friction 0: no contact dissipates (the probe reads exactly 0),
    and the box's energy out over in is 1 within its noise (measured 0.98 +- 0.02 on a
    12 d jet: the integrator's own loss)."""
    from granjet.workflow import run

    cfg = config.load(config.EXAMPLES / "small.toml").replace(
        **{"grains.restitution": 1.0, "grains.friction": 0.0})
    run_dir = run.run(cfg, out=tmp_path / "elastic")
    a = json.loads((run_dir / "summary.json").read_text())["analysis"]
    assert a["dissipation_contacts"] == 0.0
    assert abs(a["energy_closure"]) < 3 * a["energy_closure_err"] + 0.03
