"""The deck stage: engine inputs rendered from the templates in ``inputs/``.

- :mod:`.render`: the LAMMPS decks (set-up, feed, stick target) and the feed's geometry;
- :mod:`.liggghts`: the LIGGGHTS deck, contact law, schedule and input files;
- :mod:`.prepare`: a run directory from a config: the packing's pieces, the decks and the
  run record;
- :mod:`.standalone`: a run directory that needs nothing but the engine (``granjet deck``).
"""
