"""Paper Fig. 2b: T_G in the warm region above the target and at its hottest spot
against the relative grain size D_grain/D_tar, one point per analysed run.

Usage: python postprocess/fig2b_temperature_vs_grain_size.py RUN_DIR [RUN_DIR ...]
Writes fig2b_temperature_vs_grain_size.png in the current directory.
"""

import sys

from granjet.analysis import plots
from granjet.analysis.pipeline import load_analysis
from granjet.rundir.provenance import versions

if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    runs = [load_analysis(d) for d in sys.argv[1:]]
    size = [1.0 / info.target_width for info, _ in runs]  # D_grain/D_tar, d = 1
    keys = ("temperature_warm", "temperature_hot")
    ax = plots.series(
        size, [[a[k] for _, a in runs] for k in keys],
        [[a[f"{k}_err"] for _, a in runs] for k in keys], xlabel="D_grain / D_tar",
        ylabel="T_G / (rho_jet U0^2)", title="granular temperature vs grain size",
        labels=["warm region above the target", "hottest spot (target edge)"],
        logx=True, logy=True)
    print(plots.save(ax, "fig2b_temperature_vs_grain_size.png",
                     plots.provenance_line(f"{len(runs)} runs", "-", versions())))
