"""Paper Fig. 3a/b: divergence and vorticity of the mean velocity.

Usage: python postprocess/fig3_div_curl.py RUN_DIR
(an analysed run: `granjet analyze RUN_DIR` first)
"""

import sys

from granjet.analysis.report import report

if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    for path in report(sys.argv[1], only=["divergence", "vorticity"]):
        print(path)
