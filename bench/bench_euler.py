"""Time the Euler field evaluation: speed + pressure on a 400 x 400 grid.

Grid: |x| <= 2, -1 <= y <= 3 (D_jet), D_tar/D_jet = 1 (and 0.2, 5). Two timings:

* cold: a fresh :class:`JetImpact`, so the once-per-instance tables (mesh KD-tree and
  the sigma lookup grid) are included;
* warm: the same instance again (best of 3).

Baseline, measured in the same run: the same library called point by point (a Python
loop of scalar ``speed_pressure`` calls, i.e. a per-point Newton root-find) on 1000
random grid points, extrapolated linearly to the 160 000 points. The ratio says what the
vectorised inversion buys. For scale, the numpy floor (``np.hypot`` on the grid) is shown.

Run: ``python bench/bench_euler.py``; target: cold < 1 s.
"""

from __future__ import annotations

import time

import numpy as np

from granjet.euler import JetImpact


def main():
    x, y = np.meshgrid(np.linspace(-2, 2, 400), np.linspace(-1, 3, 400))
    t = time.perf_counter()
    np.hypot(x, y)
    floor = time.perf_counter() - t
    rng = np.random.default_rng(0)
    sub = rng.choice(x.size, 1000, replace=False)
    for ratio in (1.0, 0.2, 5.0):
        t = time.perf_counter()
        jet = JetImpact(ratio)
        s, p = jet.speed_pressure(x, y)
        cold = time.perf_counter() - t
        warm = min(_timed(jet, x, y) for _ in range(3))
        t = time.perf_counter()
        for k in sub:
            jet.speed_pressure(x.flat[k], y.flat[k])
        naive = (time.perf_counter() - t) * x.size / sub.size
        print(f"D_tar/D_jet = {ratio:g}: 400x400 speed+pressure  cold {cold:.3f} s  "
              f"warm {warm:.3f} s  ({np.isfinite(s).mean():.1%} of points in the fluid)")
        print(f"    baseline per-point loop (1000 pts, extrapolated) {naive:.1f} s  "
              f"-> speed-up x{naive / cold:.0f} cold, x{naive / warm:.0f} warm;  "
              f"np.hypot floor {floor * 1e3:.2f} ms")


def _timed(jet, x, y):
    t = time.perf_counter()
    jet.speed_pressure(x, y)
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
