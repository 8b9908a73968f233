"""In-situ coarse-graining (output.fields = insitu | both): the sums binned in the run
are the sums the post-hoc analysis takes from the same run's dumps, and survive a kill.

One tiny run (the small jet's physics at D_jet = 8 d, 1 + 0.6 D_tar/U0, 7 frames) with
``output.fields = "both"`` is the reference; the state it left at a moment between two
checkpoints inside the window, made an insitu-only run's, is resumed (about 25 s in all
on one free core; 44 s on this loaded machine, 2026-12-18, of which 6.6 s the test of
sums written without the sheets' flux).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from granjet.analysis import pipeline as analysis
from granjet import config
from granjet.deck import render as decks
from granjet.fields import insitu
from granjet.workflow import run
from granjet.fields.dumps import DumpSeries
from granjet.fields.budget import NORMALS, strips
from granjet.fields.ejecta import STREAM_SUMS, flux_sums
from granjet.engines.lammps_driver import LammpsDriver
from granjet.errors import ConfigError, GranjetError, InputFileError
from granjet.fields.coarse import SUMS, CoarseGrain, Grid, bin_sums, derive, fold_half
from granjet.config.contact import contact
from granjet.config import derived
from granjet.analysis.report import report

SMALL = config.EXAMPLES / "small.toml"
# frames at 1.0, 1.1, ..., 1.6 D_tar/U0 (4 blocks); checkpoints every 0.3 (0.3, ..., 1.5,
# and the end): 1.2 is inside the window
TINY = {"jet.width": 8.0, "jet.tile_length": 10.0, "time.transient": 1.0, "time.average": 0.6,
        "output.checkpoint_interval": 0.3}
KILL_AFTER = 1.4  # D_tar/U0: two frames past the checkpoint at 1.2


def tiny(fields: str) -> config.Config:
    return config.load(SMALL).replace(**TINY, **{"output.fields": fields})


@pytest.fixture(scope="module")
def runs(tmp_path_factory, lammps_available):
    """The reference, an uninterrupted run that keeps dumps and in-situ sums, and a copy
    of its run directory taken the moment it had binned the frame at KILL_AFTER, two
    frames past its last checkpoint: what a SIGKILL then would leave. The copy is made an
    insitu-only run's (its config says so, its dumps go) and resumed:
    (reference, resumed copy, the copy's insitu.h5 as killed)."""
    base = tmp_path_factory.mktemp("insitu")
    ref, killed = base / "both", base / "killed"
    cfg = tiny("both")
    every = derived.steps(cfg)["dump_every"]
    kill_step = round(KILL_AFTER * cfg.time_unit / contact(cfg).dt / every) * every
    frame = LammpsDriver._insitu_frame

    def frame_then_copy(self, step):
        seconds = frame(self, step)
        if step == kill_step:
            shutil.copytree(self.run_dir, killed)
        return seconds

    mp = pytest.MonkeyPatch()
    mp.setattr(LammpsDriver, "_insitu_frame", frame_then_copy)
    try:
        run.run(cfg, out=ref, analyze=False)
    finally:
        mp.undo()
    shutil.rmtree(killed / "dumps")  # an in-situ-only run has no dumps/ at all
    (killed / "config.toml").write_text(tiny("insitu").to_toml())
    state = json.loads((killed / "checkpoints" / "state.json").read_text())
    assert json.loads((killed / "run.json").read_text())["status"] == "running"
    assert cfg.time.transient * cfg.time_unit / contact(cfg).dt < state["step"] \
        < kill_step  # killed inside the window, past a checkpoint
    partial = insitu.InSituSums.load(killed / "insitu.h5")
    assert partial.steps[-1] == state["step"]
    run.run(resume=killed, analyze=False)
    return ref, killed, partial


@pytest.fixture(scope="module")
def both(runs):
    return runs[0]


@pytest.fixture(scope="module")
def killed_and_resumed(runs):
    return runs[1], runs[2]


def _posthoc(run_dir):
    """The post-hoc analysis's raw sums of the run's dump frames, and the frames."""
    info = analysis.load_run_info(run_dir)
    cfg = config.load(run_dir / "config.toml")
    frames = DumpSeries(run_dir / "dumps", dt=info.dt,
                        first_step=info.avg_start_step,
                        last_step=info.end_step, reader="numpy")
    cg = CoarseGrain(frames, info.box, bin_size=cfg.analysis.bin_size,
                     fold=cfg.analysis.fold, blocks=min(cfg.analysis.blocks, len(frames)))
    return cg.run().results, list(frames), info


def _envelope(grid: Grid, frames, box) -> dict:
    """Per bin and sum, what the dump's rounding can move it by, from its text precision:
    every value is written with 9 significant digits (``format float %.9g``), a relative
    error of at most half a unit in the 9th digit, 5e-9 (for a leading digit 1; 5e-10 for
    a 9), so a sum of products of rounded values moves by at most (5e-9 x the number of
    rounded factors) x the sum of the terms' magnitudes. Two kinds of term carry position
    differences instead, whose error is set by the absolute error of a position, 5e-9 x
    max|x| (L below): the offsets dx from the bin centre (|dx| <= h/2) and the target
    contact's branch x - x_c of the virial.
    Returns the bound of |in-situ - post-hoc| per sum, shape (ny, nx) each."""
    h, L = grid.bin_size, max(abs(float(b)) for b in box)
    eps, dpos = 5e-9, 5e-9 * L
    absolute = np.zeros((len(SUMS),) + grid.shape)
    force = np.zeros((len(SUMS),) + grid.shape)
    for f in frames:
        pos, vel, virial = fold_half(f.pos, f.vel, f.virial)  # then |.|: nothing flips
        absolute += bin_sums(grid, pos, np.abs(vel), f.mass, f.radius, np.abs(virial))
        force += bin_sums(grid, pos, np.abs(f.wall_force), np.ones(len(pos)), f.radius,
                          np.zeros((len(pos), 3)))
    a = dict(zip(SUMS, absolute))
    wall = dict(zip(SUMS, force))
    wall_f = wall["px"] + wall["py"]  # sum |F_wall| per bin
    bound = {"count": 0 * a["count"], "mass": eps * a["mass"], "area": 2 * eps * a["area"],
             "px": 2 * eps * a["px"], "py": 2 * eps * a["py"]}
    for k in ("mvxx", "mvyy", "mvxy"):
        bound[k] = 3 * eps * a[k]
    for k in ("sxx", "syy", "sxy"):  # 3 rounded factors, or the wall's branch
        bound[k] = 3 * eps * a[k] + 2 * dpos * wall_f
    m, pvx, pvy = a["mass"], a["px"], a["py"]
    bound.update(mdx=m * (eps * h / 2 + dpos), mdy=m * (eps * h / 2 + dpos),
                 mdxx=m * (eps * h * h / 4 + h * dpos), mdyy=m * (eps * h * h / 4 + h * dpos),
                 mdxy=m * (eps * h * h / 4 + h * dpos))
    for k, p in (("mvxdx", pvx), ("mvxdy", pvx), ("mvydx", pvy), ("mvydy", pvy)):
        bound[k] = p * (2 * eps * h / 2 + dpos)
    return bound


def test_insitu_sums_equal_the_posthoc_sums_of_the_same_run(both):
    check_sums(both, frames=7)


def check_sums(run_dir, frames: int) -> None:
    """The run's in-situ sums are the post-hoc sums of its ``frames`` dump frames, but
    for the dumps' text precision (:func:`_envelope`). Float64 summation order (the
    grains summed rank by rank, then the ranks' partial sums added, where the post-hoc
    sum goes over all grains in id order) moves a sum of n terms by at most about n
    2^-53 of the sum of their magnitudes: 1e-13 of it for the few thousand samples of a
    bin, far below the dumps' 5e-9 a factor (the 1e-13 |b| term below)."""
    ours = insitu.InSituSums.load(run_dir / "insitu.h5")
    r, frames_, info = _posthoc(run_dir)
    assert ours.steps == r.steps and len(ours.steps) == frames
    np.testing.assert_array_equal(ours.frames_per_block, r.frames_per_block)
    np.testing.assert_array_equal(ours.grid.x_edges, r.grid.x_edges)
    np.testing.assert_array_equal(ours.grid.y_edges, r.grid.y_edges)
    bound = _envelope(r.grid, frames_, info.box)
    worst = {}
    for k, name in enumerate(SUMS):
        a, b = ours.sums[:, k].sum(axis=0), r.sums[:, k].sum(axis=0)
        # 2 x the bound: the bound is first order in the rounding, plus float64 round-off
        # of the sums themselves (1e-16 relative), far below it
        over = np.abs(a - b) - 2 * bound[name] - 1e-13 * np.abs(b)
        assert over.max() <= 0, f"{name}: in-situ and post-hoc differ by more than the " \
                                f"dumps' text precision allows, by {over.max():.3g}"
        # per block too (the frames go in the same blocks)
        for blk in range(len(ours.sums)):
            np.testing.assert_allclose(ours.sums[blk, k], r.sums[blk, k], rtol=1e-6,
                                       atol=2 * bound[name].max() + 1e-12, err_msg=name)
        big = np.abs(b) > 0
        worst[name] = float(np.max(np.abs(a - b)[big] / np.abs(b)[big])) if big.any() else 0
    print("max relative difference of the sums:", json.dumps(worst))
    # the counts are integers: the same grains in the same bins, exactly
    np.testing.assert_array_equal(ours.sums[:, 0], r.sums[:, 0])
    assert ours.sums[:, 0].sum() > 1000  # a real jet, not an empty window


def test_insitu_fields_equal_the_posthoc_fields(both):
    check_fields(both)


def check_fields(run_dir, min_valid: int = 50) -> None:
    """The fields derived from either set of sums differ by no more than the sums'
    rounding bound carried through derive() to first order (each sum moved alone by its
    bound, the field changes added up), times 2 for the second order; on at least
    ``min_valid`` bins with enough samples."""
    ours = insitu.InSituSums.load(run_dir / "insitu.h5")
    r, frames, info = _posthoc(run_dir)
    grid = r.grid
    kw = dict(rho_jet=info.jet_density, target_width=info.target_width,
              min_samples=20, wall="slip")
    a = derive(ours.sums.sum(axis=0), ours.n_frames, grid, **kw)
    b = derive(r.sums.sum(axis=0), r.n_frames, grid, **kw)
    bound = _envelope(grid, frames, info.box)
    total = r.sums.sum(axis=0)
    names = ("ux", "uy", "speed", "pressure", "temperature", "packing_fraction", "density",
             "sigma_xx", "sigma_yy", "sigma_xy")
    allowed = {n: np.zeros(grid.shape) for n in names}
    for k, name in enumerate(SUMS):
        moved = total.copy()
        moved[k] += bound[name]
        c = derive(moved, r.n_frames, grid, valid=b["valid"], **{x: kw[x] for x in
                                                                 ("rho_jet", "target_width",
                                                                  "wall")})
        for n in names:
            allowed[n] += np.nan_to_num(np.abs(c[n] - b[n]))
    np.testing.assert_array_equal(a["valid"], b["valid"])
    assert a["valid"].sum() > min_valid
    worst = {}
    for n in names:
        va, vb = a[n][b["valid"]], b[n][b["valid"]]
        diff = np.abs(va - vb)
        assert np.all(diff <= 2 * allowed[n][b["valid"]] + 1e-12 * np.abs(vb)), n
        # relative per bin, and relative to the field's largest value
        worst[n] = (float(np.max(diff / np.maximum(np.abs(vb), 1e-300))),
                    float(np.max(diff) / np.max(np.abs(vb))))
    print("max relative difference of the fields (per bin, to the field's max):",
          json.dumps(worst))


def _flux_envelope(frames, control, box):
    """Per frame, what the dumps' rounding can move the sheets' flux sums
    (:func:`granjet.fields.ejecta.flux_sums`, shape (2, len(STREAM_SUMS))) by, as
    :func:`_envelope` bounds the bins' sums: 2 rounded factors in ``m v_n``, 3 in ``m v_a
    v_n`` and in the virial (``c_sa``, or the target contact's ``F x (x - x_c)``, whose
    branch is a position difference: 2 x 5e-9 max|x| x |F|); and the sums of the terms'
    magnitudes, for the summation order's part. Returns (bound, magnitudes), shape
    (frames, 2, len(STREAM_SUMS)) each; the counts' bound is 0 (the same grains)."""
    eps, dpos = 5e-9, 5e-9 * max(abs(float(b)) for b in box)
    strip = 2.0  # flux_sums' default, as both paths use it
    bound = np.zeros((len(frames), 2, len(STREAM_SUMS)))
    size = np.zeros_like(bound)
    for i, f in enumerate(frames):
        x, y = f.pos[:, 0], f.pos[:, 1]
        at = strips(x, y, *control, strip)
        for row, (sign, side) in enumerate(((1.0, "right"), (-1.0, "left"))):
            for face in (side, "bottom"):
                k = at[face] & (f.types == 1) & (np.sign(x) == sign)
                nx, ny = NORMALS[face]  # one of them is 0, the other +-1
                m, (vx, vy) = f.mass[k], np.abs(f.vel[k]).T
                sxx, syy, sxy = np.abs(f.virial[k]).T
                vn = np.abs(nx) * vx + np.abs(ny) * vy
                sxn, syn = np.abs(nx) * sxx + np.abs(ny) * sxy, np.abs(nx) * sxy + np.abs(ny) * syy
                wall = 2 * dpos * np.abs(f.wall_force[k]).sum(axis=1)
                mag = np.array([0.0, np.sum(m * vn), np.sum(m * vx * vn + sxn),
                                np.sum(m * vy * vn + syn)]) / strip
                size[i, row] += mag
                bound[i, row] += np.array([0.0, 2 * eps * mag[1],
                                           3 * eps * mag[2] + np.sum(wall) / strip,
                                           3 * eps * mag[3] + np.sum(wall) / strip])
    return bound, size


def check_fluxes(run_dir, frames: int) -> None:
    """The sheets' flux sums through the control box, per frame, and the flux rule's
    Psi0 and exit speed the analysis derives from them: in situ, from the dumps.

    Each per-frame flux sum may differ by twice its rounding bound (:func:`_flux_envelope`,
    first order in the rounding, 2x for the second) plus the summation order's part: the
    in-situ sum adds the grains in the strips rank by rank (each rank in id order), then
    the ranks' two partial sums; the post-hoc one adds them all in id order; two float64
    sums of the same n terms in different orders differ by at most (n + 1) 2^-53 x the
    sum of their magnitudes (n <= a few tens in the strips: 1e-14 of it, 1e-6 of the
    rounding's 5e-9). Psi0 = atan2(P_x, -P_y) of the frames' total and the exit speed
    |P| / M move, to first order, by (|P_y| dP_x + |P_x| dP_y) / |P|^2 and
    (|P_x| dP_x + |P_y| dP_y) / (|P| M) + speed dM / M for the totals' bounds dP, dM;
    they may differ by twice that."""
    ours = insitu.InSituSums.load(run_dir / "insitu.h5")
    _, frames_, info = _posthoc(run_dir)
    control = insitu.control(info)
    assert ours.control == pytest.approx(control, rel=1e-15)
    theirs = np.array([flux_sums(f.pos, f.vel, f.mass, f.types, f.virial, *control)
                       for f in frames_])
    mine = np.asarray(ours.flux_frames)
    assert mine.shape == theirs.shape == (frames, 2, len(STREAM_SUMS))
    np.testing.assert_array_equal(mine[..., 0], theirs[..., 0])  # the same grains
    assert np.all(theirs[..., 0].sum(axis=0) > 5 * frames)  # both sheets cross, every frame
    bound, size = _flux_envelope(frames_, control, info.box)
    n = theirs[..., 0].sum(axis=1, keepdims=True)[..., None]
    allowed = 2 * bound + (n + 1) * 2.0 ** -53 * size
    over = np.abs(mine - theirs) - allowed
    assert over.max() <= 0, f"flux sums differ by {over.max():.3g} more than allowed"
    # the blocks' sums are the frames' (added in other groups: a few 2^-53 of them)
    np.testing.assert_allclose(ours.fluxes.sum(axis=0), mine.sum(axis=0), rtol=1e-14,
                               atol=1e-14 * np.abs(mine).sum())
    print("flux sums: max |in situ - dumps| / allowed:",
          float(np.max(np.abs(mine - theirs)[..., 1:] / allowed[..., 1:])))
    # the analysis's headline numbers from either
    a = analysis.analyze(run_dir, figures=False)
    b = analysis.analyze(run_dir, figures=False, source="dumps")
    assert a["psi0_method"] == b["psi0_method"] == "flux"
    _, M, Px, Py = theirs.sum(axis=(0, 1))
    _, dM, dPx, dPy = (2 * bound + (n + 1) * 2.0 ** -53 * size).sum(axis=(0, 1))
    P2, speed = Px ** 2 + Py ** 2, b["exit_speed"]
    d_psi = np.degrees((abs(Py) * dPx + abs(Px) * dPy) / P2)
    d_speed = (abs(Px) * dPx + abs(Py) * dPy) / (np.sqrt(P2) * M) + speed * dM / M
    assert abs(a["psi0_deg"] - b["psi0_deg"]) <= 2 * d_psi, (a["psi0_deg"], b["psi0_deg"])
    assert abs(a["exit_speed"] - speed) <= 2 * d_speed, (a["exit_speed"], speed)
    assert np.isfinite(a["psi0_deg"]) and a["psi0_samples"] == b["psi0_samples"] > 0
    print(f"flux Psi0: in situ {a['psi0_deg']!r}, dumps {b['psi0_deg']!r} (allowed "
          f"{2 * d_psi:.2g} deg); exit speed {a['exit_speed']!r}, {speed!r} (allowed "
          f"{2 * d_speed:.2g})")


def test_insitu_flux_sums_and_psi0_equal_the_posthoc_ones(both):
    check_fluxes(both, frames=7)


def test_analysis_from_insitu_matches_analysis_from_dumps(both):
    """granjet analyze on the in-situ sums (the default for output.fields = both) and
    --from dumps: the same headline numbers, the in-situ one marked as such."""
    a = analysis.analyze(both, figures=False)
    b = analysis.analyze(both, figures=False, source="dumps")
    assert a["fields_source"] == "insitu" and b["fields_source"] == "dumps"
    assert a["frames_used"] == b["frames_used"] == 7 and a["unavailable"] == {}
    # both sum the sheets' momentum flux out of the same control box (the contact stress
    # across its sides counted), over the same 7 frames: the in-situ sums from the
    # engine's own arrays at the frame steps, the dumps' from those frames' text. Their
    # Psi0 and exit speed (and the region estimator's beside them) differ by the dumps'
    # text precision only (%.9g: 1e-9 relative a value), the 1e-6 of the fields below
    assert a["psi0_method"] == b["psi0_method"] == "flux"
    for key in ("psi0_deg", "exit_speed", "psi0_err_deg", "psi0_err_frames_deg",
                "psi0_region_deg", "exit_speed_region", "temperature_warm", "euler_speed_rms",
                "divergence_median", "centreline_packing"):
        # fields from the two sums agree to ~1e-9 (tests above); statistics of them
        # (means, medians, fits) move by as little
        if isinstance(b[key], dict):
            for k in b[key]:
                assert a[key][k] == pytest.approx(b[key][k], rel=1e-6, nan_ok=True), key
        else:
            assert a[key] == pytest.approx(b[key], rel=1e-6, nan_ok=True), key
    assert np.isfinite(a["psi0_deg"]) and a["psi0_samples"] == b["psi0_samples"] > 0
    assert a["psi0_region_samples"] == b["psi0_region_samples"] > 0
    print(f"flux Psi0: in situ {a['psi0_deg']!r}, dumps {b['psi0_deg']!r}; region "
          f"{a['psi0_region_deg']!r}, {b['psi0_region_deg']!r}")


def test_insitu_sums_without_the_flux_give_the_region_estimator(both, tmp_path):
    """In-situ sums written before the in-situ path summed the sheets' flux (no fluxes
    dataset) still analyse, to the region estimator's Psi0, and say so."""
    run = tmp_path / "old"
    shutil.copytree(both, run, ignore=shutil.ignore_patterns("dumps", "figures"))
    import h5py

    with h5py.File(run / "insitu.h5", "a") as f:
        del f["fluxes"], f["flux_frames"]
        del f.attrs["control"]
    a = analysis.analyze(run, figures=False)
    b = analysis.analyze(both, figures=False)
    assert a["psi0_method"] == "region" and b["psi0_method"] == "flux"
    assert a["psi0_deg"] == pytest.approx(b["psi0_region_deg"], rel=1e-12)


def assert_same_sums(ours, ref):
    """Two runs' in-situ sums (:class:`granjet.fields.insitu.InSituSums`) equal bit for
    bit: their frames, blocks, bins, streams and fluxes."""
    assert ours.steps == ref.steps and ours.step == ref.step
    np.testing.assert_array_equal(ours.frames_per_block, ref.frames_per_block)
    np.testing.assert_array_equal(ours.sums, ref.sums)
    np.testing.assert_array_equal(ours.streams, ref.streams)
    np.testing.assert_array_equal(ours.fluxes, ref.fluxes)
    np.testing.assert_array_equal(ours.flux_frames, ref.flux_frames)
    assert ours.outside == ref.outside


def test_killed_and_resumed_insitu_run_gives_the_uninterrupted_sums(both, killed_and_resumed):
    """Killed two frames past a checkpoint, resumed from it as an insitu-only run: it
    re-bins those two frames (and the rest) onto the checkpointed sums, and the result is
    the uninterrupted run's, bit for bit: serial LAMMPS is deterministic, a resume replays
    the same steps, the grains are binned in id order, and without a dump the deck still
    has the frames' stresses computed at the frame steps (an undumped run reading c_sa
    from another step, or a sum counted twice or lost, would differ)."""
    out, partial = killed_and_resumed
    ref = insitu.InSituSums.load(both / "insitu.h5")
    ours = insitu.InSituSums.load(out / "insitu.h5")
    assert_same_sums(ours, ref)
    assert 0 < partial.n_frames < ref.n_frames
    # and checkpoint hygiene: only the last checkpoint's sums remain
    assert sorted(p.name for p in (out / "checkpoints").glob("insitu.*.h5")) == \
        [f"insitu.{ours.step}.h5"]


def test_insitu_only_run_writes_no_dumps_and_says_what_it_lacks(killed_and_resumed):
    out = killed_and_resumed[0]
    assert not (out / "dumps").exists()  # not even an empty directory
    a = analysis.analyze(out, figures=False)
    assert a["fields_source"] == "insitu" and set(a["unavailable"]) == {"snapshot", "frames"}
    assert "output.fields = 'insitu'" in a["unavailable"]["snapshot"]
    with pytest.raises(GranjetError, match="kept no per-grain dumps"):
        report(out, only=["snapshot"])
    with pytest.raises(InputFileError, match="keeps no per-grain dumps"):
        analysis.analyze(out, figures=False, source="dumps")


def test_window_puts_frames_in_the_post_hoc_blocks():
    class F:  # a frame of one grain
        pos, vel = np.zeros((1, 2)), np.zeros((1, 2))
        mass = radius = np.ones(1)
        virial = np.zeros((1, 3))

    for frames, blocks in ((7, 4), (31, 4), (12, 3), (5, 5)):
        w = insitu.Window(100, 10, 100 + 10 * (frames - 1), blocks)
        ours = np.bincount([w.block(100 + 10 * k) for k in range(frames)], minlength=blocks)
        cg = CoarseGrain([F()] * frames, (-1, 1, -1, 1), bin_size=0.5, blocks=blocks).run()
        np.testing.assert_array_equal(ours, cg.results.frames_per_block)
    assert w.block(105) is None and w.block(90) is None and w.block(150) is None


def test_insitu_needs_lammps_and_the_driver():
    cfg = config.load(SMALL)
    with pytest.raises(ConfigError, match=r"output.fields = 'insitu': must be 'dumps' with "
                                          r"run.engine = 'liggghts'"):
        cfg.replace(**{"output.fields": "insitu", "run.engine": "liggghts"})
    with pytest.raises(ConfigError, match=r"output.fields = 'sometimes': must be one of "
                                          r"'dumps', 'insitu', 'both'"):
        cfg.replace(**{"output.fields": "sometimes"})


def test_deck_refuses_insitu(tmp_path):
    from granjet.deck.standalone import write_deck

    with pytest.raises(ConfigError, match=r"output.fields = 'both': must be 'dumps' for "
                                          r"`granjet deck`"):
        write_deck(config.load(SMALL).replace(**{"output.fields": "both"}), tmp_path / "d")
    assert not (tmp_path / "d").exists()


def test_deck_keeps_the_dump_only_when_asked():

    for mode in ("dumps", "insitu", "both"):
        lines = decks.lammps_deck(config.load(SMALL).replace(**{"output.fields": mode}))
        lines = lines.splitlines()
        dump = next(k for k, ln in enumerate(lines) if ln.startswith("dump            frames"))
        undump = [k for k, ln in enumerate(lines) if ln.startswith("undump")]
        fix = [ln for ln in lines if ln.startswith("fix             insitu all ave/time")]
        # insitu: the dump is defined, then removed before any run: no frame is written
        assert (undump != []) == (mode == "insitu") and all(k > dump for k in undump), mode
        assert (fix != []) == (mode != "dumps"), mode
