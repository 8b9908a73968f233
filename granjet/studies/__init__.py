"""Many runs: replicas over seeds, sweeps over settings, the studies' figures and fits,
and ``granjet paper``.

- :mod:`.sweep`: a grid of configs, each point a run, and one table;
- :mod:`.replicas`: one config over seeds, combined;
- :mod:`.figures`: the studies' figures and fits;
- :mod:`.paper`: every figure of the paper from one command.
"""
