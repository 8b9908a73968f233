"""Paper Fig. 4a/b: speed and pressure contours, DEM (solid) vs Euler (dashed),
with centre-line profiles, and the free surface.

Usage: python postprocess/fig4_contours.py RUN_DIR
(an analysed run: `granjet analyze RUN_DIR` first)
"""

import sys

from granjet.analysis.report import report

if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for path in report(sys.argv[1],
                       only=["speed_contours", "pressure_contours", "free_surface"]):
        print(path)
