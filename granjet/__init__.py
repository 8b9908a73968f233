"""granjet: dense granular jet impact, simulated (LAMMPS, LIGGGHTS) and compared with the
exact 2D perfect-fluid solution.

From Python::

    import granjet
    cfg = granjet.Config.load("small")            # a shipped example, a TOML file, or None
    run = granjet.simulate(cfg, "runs/small")     # simulate and analyse -> Run
    run = granjet.open_run("runs/small")          # or open a run made before
    run.status, run.summary["analysis"]["psi0_deg"]
    fields = run.fields()                         # named arrays, units, x/y in d and D_jet
    fields.to_xarray()                            # an xarray.Dataset (xarray optional)

``granjet.examples()`` lists the shipped configs. Messages go to the logger "granjet".
"""

from granjet.api import Config, Fields, Run, examples, open_run, simulate
from granjet.errors import ConfigError, EngineError, GranjetError, InputFileError
from granjet.version import __version__

__all__ = ["Config", "ConfigError", "EngineError", "Fields", "GranjetError",
           "InputFileError", "Run", "__version__", "examples", "open_run", "simulate"]
