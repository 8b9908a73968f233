"""DEM engines: LAMMPS in-process through its Python module, LIGGGHTS as a subprocess."""
