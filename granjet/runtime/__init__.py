"""Loading LAMMPS and MPI: what a launcher started, and LAMMPS instances on it.

- :mod:`.mpi`: the MPI world an MPI launcher (``mpiexec``, ``srun``) started, messages
  between granjet's ranks, and the MPI library LAMMPS needs, loaded first;
- :mod:`.lammps`: the one place that imports the ``lammps`` module and opens instances.

Below every stage that runs LAMMPS (the packing protocol, the engines); imports nothing
of them.
"""
