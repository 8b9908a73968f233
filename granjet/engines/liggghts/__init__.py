"""LIGGGHTS as a second engine: the same jet, from the same prepared run directory.

LIGGGHTS 3.8 (Debian) has no Python module and exits (or calls MPI_Abort) on any input
error, so it runs as a subprocess under a pseudo-terminal (otherwise an MPI_Abort loses
its last words), and the whole run loop lives in the deck
(``inputs/liggghts/jet.liggghts.j2``): chunks of ``log_every`` steps joined by
``label``/``jump``, tiles of jet added between chunks, one ``GRANJET ledger`` line per
chunk that this module turns into the same ``ledger.csv`` as the LAMMPS driver, and
checkpoints. Every decision in the loop follows from the step count alone, exactly as in
the LAMMPS driver, so granjet computes the schedule (feed steps, checkpoint steps) up
front and writes it into the deck as index variables.

Files this engine adds to a run directory prepared by :func:`granjet.deck.prepare.prepare`:

``in.jet.liggghts``
    the rendered deck (``in.resume.liggghts`` when resuming);
``plate.stl``
    the target outline as a triangle mesh (LIGGGHTS's finite walls are meshes);
``feed.dump``
    every tile of jet the run will add: one dump snapshot per feed step, its grains
    already shifted to their place (``read_dump ... add yes`` in the deck). LIGGGHTS 3.8
    has no ``read_data ... add``, and its ``read_dump`` resets the time step to the
    snapshot's, so each snapshot carries the step it is read at;
``stick.liggghts``
    (stick target) the commands that stop grains touching the target;
``log.liggghts``, ``liggghts.out``
    LIGGGHTS's log and everything it printed;
``ledger.csv``, ``dumps/``, ``checkpoints/``
    as for LAMMPS.

The package is split by job: :mod:`granjet.deck.liggghts` (contact law, schedule, input
files, the deck: the deck stage's),
:mod:`.process` (the binary, its version, the pseudo-terminal), :mod:`.output` (its
``GRANJET`` lines, errors and dumps) and :mod:`.runner` (the run loop,
:class:`LiggghtsEngine`). Their names are re-exported here.

Differences from the LAMMPS engine (all documented in :func:`liggghts_contact` and
below):

* grains are spheres for their rotation (LIGGGHTS 2D keeps I = 2/5 m r^2; LAMMPS's
  ``nve/sphere disc`` uses the disk's I = 1/2 m r^2). Masses are the same: in 2D
  LIGGGHTS's ``set density rho`` gives mass rho pi r^2, so rho = 1 = granjet's areal
  density;
* LIGGGHTS's hooke/stiffness damping is ``m_eff * gamman``, LAMMPS's restitution-based
  damping ``~ sqrt(m_eff kn)``: matched exactly at a reference pair, the restitution of
  other pairs differs slightly (:func:`restitution_spread`);
* LIGGGHTS checks the Coulomb limit on the spring force alone and drops the tangential
  damping while sliding; LAMMPS includes the damping in the check;
* the target is a mesh (type 3) instead of a region; its contacts are frictionless
  (``coefficientFriction`` 0 for every pair with type 3), the grain-target damping is
  matched at m_eff = m_ref;
* the box's periodic z spans ``[-ZHALF, ZHALF]`` (LIGGGHTS's mesh neighbour lists need
  a z-thickness above r_max + cutoff/2), so the dump header's z bounds differ;
* ``pair_overlap`` in the ledger: LIGGGHTS's in-deck variables cannot compute it cheaply;
  it is NaN before the averaging window and filled from the dump frames (every row with a
  frame) after the run (:func:`fill_pair_overlap`);
* above the flux line forces are zeroed with ``fix setforce ... region`` (LAMMPS: a
  dynamic group, which this LIGGGHTS lacks); stray grains there are deleted between
  chunks with ``group ... variable`` + ``delete_atoms group`` (same rule as LAMMPS);
* the ledger row of a chunk is printed before that step's stray removal and feed (after
  ``read_dump`` no compute is current); granjet adds the fed tiles (known exactly) and
  subtracts the removed strays from the atom count;
* stick target: touching grains become type 2 (``group touch variable``), get zero
  velocity and ``fix freeze``; this ``set`` cannot zero omega, so the dumps get
  omegaz = 0 for type-2 grains afterwards;
* a round jet (``jet.geometry = "axisymmetric"``, ``inputs/liggghts/jet3d.liggghts.j2``):
  the disk is a closed mesh (``disk.stl``, :func:`disk_stl`: a prism on a regular
  polygon of :data:`DISK_SEGMENTS` sides, its area 0.07 % short of the disk's) where
  LAMMPS has an exact cylinder region; the dumps' disk force (``wfx wfy wfz``) is the
  wall fix's stored force (``store_force yes``) and the contact point (``wcx wcy wcz``),
  which LIGGGHTS 3.8 does not keep per grain, is added from the disk's geometry
  (:func:`.output.disk_contact_points`); there is no ``target.csv`` (the disk's pressure
  profile, ``p_max``), as for the planar LIGGGHTS run;
  LAMMPS's cost-only shortcuts (the rigid feed's mutual contacts excluded, wall contacts
  only near the disk) are not made;
* MPI: not available. ``read_dump ... add yes`` segfaults under OpenMPI in
  ``FixContactHistoryMesh::unpack_exchange`` (mesh target's contact history) when it
  migrates the new grains; ranks > 1 raise a GranjetError saying so.
"""

from __future__ import annotations

from granjet.deck import liggghts as deck
from granjet.engines.liggghts import output, process, runner
from granjet.deck.liggghts import (_RAW_COLUMNS, DISK_SEGMENTS, DUMP_COLUMNS, DUMP_COLUMNS_3D,
    DUMP_FORMAT, FEED_ID_BASE, TYPE_MOBILE, TYPE_STUCK, TYPE_TARGET, ZHALF, LiggghtsContact,
    Schedule, disk_stl, liggghts_contact, liggghts_deck, liggghts_stick, liggghts_variables,
    plate_stl, read_tile, restitution_spread, schedule, write_feed_dump, write_inputs)
from granjet.engines.liggghts.output import (_CHECKPOINT, _LEDGER, fill_pair_overlap,
    finish_dumps, fix_dump_header, last_error, pair_overlap_from_dumps)
from granjet.engines.liggghts.process import (LIGGGHTS, _read_lines, _spawn_pty, liggghts_binary,
    liggghts_version)
from granjet.engines.liggghts.runner import LiggghtsEngine, LiggghtsRun, run_liggghts

__all__ = [
    "DISK_SEGMENTS", "DUMP_COLUMNS", "DUMP_COLUMNS_3D", "DUMP_FORMAT", "FEED_ID_BASE",
    "LIGGGHTS", "TYPE_MOBILE", "TYPE_STUCK",
    "TYPE_TARGET", "ZHALF", "LiggghtsContact", "LiggghtsEngine", "LiggghtsRun", "Schedule",
    "deck", "disk_stl", "fill_pair_overlap", "finish_dumps", "fix_dump_header", "last_error",
    "liggghts_binary", "liggghts_contact", "liggghts_deck", "liggghts_stick",
    "liggghts_variables", "liggghts_version", "output", "pair_overlap_from_dumps",
    "plate_stl", "process", "read_tile", "restitution_spread", "run_liggghts", "runner",
    "schedule", "write_feed_dump", "write_inputs", "_CHECKPOINT", "_LEDGER", "_RAW_COLUMNS",
    "_read_lines", "_spawn_pty",
]
