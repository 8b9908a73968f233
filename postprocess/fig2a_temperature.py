"""Paper Fig. 2a: granular temperature T_G/(rho_jet U0^2) of the half jet.

Usage: python postprocess/fig2a_temperature.py RUN_DIR
(an analysed run: `granjet analyze RUN_DIR` first)
"""

import sys

from granjet.analysis.report import report

if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for path in report(sys.argv[1], only=["temperature"]):
        print(path)
