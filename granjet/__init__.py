"""granjet: dense granular jet impact, simulated (LAMMPS, LIGGGHTS) and compared with the
exact 2D perfect-fluid solution."""

__version__ = "0.1.0"
