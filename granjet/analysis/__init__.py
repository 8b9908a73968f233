"""The analysis stage: from a run directory to numbers and figures.

- :mod:`.pipeline`: dumps (or in-situ sums) -> fields -> Euler comparison -> fields.h5
  and summary.json;
- :mod:`.numbers`: the registry of headline numbers (name, unit, definition, format),
  which the tables, the studies and the command line read;
- :mod:`.report`: the figures of an analysed run;
- :mod:`.plots`: matplotlib drawing, one function per figure;
- :mod:`.euler_report`: the exact Euler solution alone (``granjet euler``).
"""
