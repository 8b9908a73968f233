"""A run end to end: prepare the run directory, drive the engine, analyse
(:mod:`.run`), on one process or as the ranks an MPI launcher started."""
