"""Paper Fig. 1b/c: snapshot of the grains coloured by speed (stuck grains blue).

Usage: python postprocess/fig1_snapshot.py RUN_DIR
(an analysed run: `granjet analyze RUN_DIR` first)
"""

import sys

from granjet.analysis.report import report

if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for path in report(sys.argv[1], only=["snapshot"]):
        print(path)
