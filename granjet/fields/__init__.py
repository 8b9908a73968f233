"""The fields stage: from engine outputs to time-averaged fields and the target's load.

- :mod:`.dumps`: reading and writing dump frames (MDAnalysis or numpy);
- :mod:`.coarse`: the coarse-graining kernels (array functions) and their analyses;
- :mod:`.ejecta`: the ejecta angle Psi0 and the exit speed;
- :mod:`.target`: the target's load, its pressure profile and the momentum balance;
- :mod:`.insitu`: the same raw sums binned during the run;
- :mod:`.h5io`: fields and their raw sums in HDF5.

Nothing here imports an engine: the kernels take arrays.
"""
