"""The packing stage: jammed (or looser) periodic packings of polydisperse disks, made
once by a LAMMPS FIRE protocol and cached, and cut into the pieces the jet is fed in
(:mod:`.jamming`).
"""

from granjet.packing.jamming import (Packing, cache_root, check_not_jammed, is_cached,
                                     make_packing, packing_for, pieces, write_lammps_data)

__all__ = ["Packing", "cache_root", "check_not_jammed", "is_cached", "make_packing",
           "packing_for", "pieces", "write_lammps_data"]
