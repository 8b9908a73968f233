"""The run directory's contract: its layout, the typed run record, the simulation's
summary, the lock, and the provenance every output carries.

- :mod:`.layout`: file names, the ledger's columns, ``summary.json``'s sections;
- :mod:`.record`: :class:`RunRecord`, the typed ``run.json``;
- :mod:`.summary`: summary.json's ``simulation`` section, from the ledger;
- :mod:`.lock`: one process drives a run directory at a time;
- :mod:`.provenance`: the config, seed and versions behind an output.

The layout's names and the record are re-exported here (``rundir.RUN_FILE``).
"""

from granjet.rundir.layout import (ANALYSIS, CHECKPOINTS_DIR, CONFIG_FILE, DUMPS_DIR,
                                   ENERGY_PROBE_FILE,
                                   FIELDS_FILE, INSITU_FILE, LEDGER_COLUMNS, LEDGER_FILE,
                                   RUN_FILE, SIMULATION, STATE_FILE, SUMMARY_FILE,
                                   TARGET_FILE, ledger_header, ledger_line, merge_summary,
                                   merge_summary_file, read_ledger, read_run, read_summary,
                                   target_header, tile_file, write_run)
from granjet.rundir.record import SCHEMA, STEP_KEYS, RunRecord

__all__ = ["ANALYSIS", "CHECKPOINTS_DIR", "CONFIG_FILE", "DUMPS_DIR", "ENERGY_PROBE_FILE",
           "FIELDS_FILE",
           "INSITU_FILE", "LEDGER_COLUMNS", "LEDGER_FILE", "RUN_FILE", "RunRecord", "SCHEMA",
           "SIMULATION", "STATE_FILE", "STEP_KEYS", "SUMMARY_FILE", "TARGET_FILE",
           "ledger_header", "ledger_line", "merge_summary", "merge_summary_file",
           "read_ledger", "read_run", "read_summary", "target_header", "tile_file",
           "write_run"]
