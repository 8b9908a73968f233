"""granjet from Python: configs, runs and their fields as objects.

>>> import granjet
>>> cfg = granjet.Config.load("small").replace(**{"jet.width": 14})
>>> run = granjet.simulate(cfg, "runs/w14")        # simulate and analyse  # doctest: +SKIP
>>> run = granjet.open_run("runs/w14")            # or open one made before  # doctest: +SKIP
>>> run.summary["analysis"]["psi0_deg"], run.fields().to_xarray()  # doctest: +SKIP

Everything here is a thin layer over the modules the ``granjet`` command uses, so a
notebook and the command make the same run directory. Messages go to the logger
``"granjet"`` (:mod:`granjet.log`); nothing is printed and no plotting backend is chosen.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from granjet import rundir
from granjet.config import Config, load
from granjet.config.shipped import examples as shipped_examples
from granjet.errors import InputFileError
from granjet.rundir.lock import holder

# The stages that simulate, analyse and read fields are imported where they are used:
# they bring h5py, MDAnalysis and matplotlib, which `import granjet` does without.

__all__ = ["Config", "Fields", "Run", "examples", "open_run", "simulate"]


def examples() -> dict[str, str]:
    """The shipped example configs: name -> what it is (``Config.load(name)`` loads one)."""
    return shipped_examples()


def simulate(config: Config | str | Path | None = None, out: str | Path | None = None, *,
             ranks: int | None = None, engine: str | None = None, overwrite: bool = False,
             analyze: bool = True) -> "Run":
    """Simulate a jet (and analyse it) into a run directory, as ``granjet run`` does.

    Parameters
    ----------
    config : Config, path, example name or None
        None is the built-in default; ``"small"`` a shipped example.
    out : path, optional
        The run directory (default ``runs/<config name>``, or ``runs/run`` for a
        :class:`Config` object).
    ranks, engine : optional
        Override ``run.ranks`` and ``run.engine``.
    overwrite : bool
        Replace a run already in ``out``.
    analyze : bool
        Coarse-grain and compare with Euler at the end (fields.h5, figures).

    Returns
    -------
    Run

    Raises
    ------
    GranjetError
        A bad config, a busy or occupied run directory, an engine failure; the message
        says which and what to do.
    """
    from granjet.workflow.run import run

    return Run(run(config, out=out, ranks=ranks, engine=engine, overwrite=overwrite,
                   analyze=analyze))


def open_run(path: str | Path) -> "Run":
    """The run in a run directory (one that ``granjet run`` or :func:`simulate` made)."""
    return Run(path)


class Run:
    """A run directory.

    Attributes
    ----------
    path : Path
        The run directory, absolute.
    """

    def __init__(self, path: str | Path):
        path = Path(path)
        if not (path / rundir.RUN_FILE).is_file():
            what = "not found" if not path.exists() else "not a granjet run directory (no run.json)"
            raise InputFileError(f"run directory {path}: {what}")
        self.path = path.resolve()

    def __repr__(self) -> str:
        return f"Run({str(self.path)!r}, status={self.status!r})"

    @cached_property
    def config(self) -> Config:
        """The run's resolved config (``config.toml``)."""
        return load(self.path / rundir.CONFIG_FILE)

    @property
    def info(self) -> dict:
        """``run.json`` as a dict: step counts, time step, contact law, packing, provenance
        (:attr:`record` is the same, typed)."""
        return self.record.to_dict()

    @property
    def record(self) -> rundir.RunRecord:
        """The run record (``run.json``), typed: :class:`granjet.rundir.RunRecord`."""
        return rundir.read_run(self.path)

    @property
    def summary(self) -> dict:
        """``summary.json`` as it is now (``{}`` before the engine has finished)."""
        return rundir.read_summary(self.path)

    @property
    def status(self) -> str:
        """One of ``"prepared"`` (never started), ``"running"`` (a live process holds the
        run directory), ``"stopped"`` (started, not finished, nobody running it: resume
        it), ``"complete"`` (simulated, not analysed) and ``"analysed"``."""
        state = self.record.status
        who = holder(self.path)
        if state != "complete" and who is not None:
            return "running"
        if state == "complete":
            return "analysed" if rundir.ANALYSIS in self.summary else "complete"
        return "prepared" if state == "prepared" else "stopped"

    def frames(self, window: bool = True, skip_broken: bool = False,
               reader: str = "auto") -> Iterator:
        """The dump frames, in step order, read one at a time.

        Parameters
        ----------
        window : bool
            Only the frames of the averaging window (what the analysis uses), else all.
        skip_broken : bool
            Leave out unreadable frames instead of raising.
        reader : {"auto", "mdanalysis", "numpy"}
            As :func:`granjet.fields.dumps.read_frame`: "auto" reads binary dumps with numpy,
            text and gzip ones with MDAnalysis.

        Yields
        ------
        granjet.dumps.Frame
            Positions (d), velocities (U0), radii, masses, contact virials of one frame.
        """
        from granjet.fields.dumps import DumpSeries

        if self.config.output.fields == "insitu":
            raise InputFileError(f"run directory {self.path}: kept no per-grain dump frames "
                                 "(output.fields = 'insitu': the grains were binned during "
                                 "the run, insitu.h5)")
        info = self.record
        first = info.avg_start_step if window else None
        yield from DumpSeries(self.path / rundir.DUMPS_DIR, dt=info.dt,
                              first_step=first, last_step=info.end_step,
                              skip_broken=skip_broken, reader=reader)

    def fields(self) -> "Fields":
        """The coarse-grained fields (``fields.h5``) of an analysed run."""
        return Fields.read(self.path / rundir.FIELDS_FILE)

    def analyze(self, complete_frames: bool = False, figures: bool = True,
                source: str | None = None) -> dict:
        """(Re-)analyse the run, as ``granjet analyze`` (``source``: its ``--from``);
        returns the numbers."""
        from granjet.analysis.pipeline import analyze

        return analyze(self.path, complete_frames=complete_frames, figures=figures,
                       source=source)

    def resume(self, ranks: int | None = None, analyze: bool = True) -> "Run":
        """Continue a stopped run from its last checkpoint, as ``granjet run --resume``."""
        from granjet.workflow.run import run

        run(resume=self.path, ranks=ranks, analyze=analyze)
        return self


@dataclass(frozen=True, eq=False)
class Fields(Mapping):
    """Coarse-grained fields on the bin grid: a mapping of name -> array (ny, nx).

    Attributes
    ----------
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres in d (mean grain diameters).
    jet_width : float
        D_jet in d; ``x_jet = x / jet_width`` and ``y_jet`` are the centres in D_jet, the
        unit of the figures.
    units, long_names : dict of str -> str
        Each field's unit (``"U0"``, ``"rho_jet U0^2"``, ...) and description.
    attrs : dict
        The file's attributes: config, seed, versions, the analysis' numbers, ...
    """

    x: np.ndarray
    y: np.ndarray
    data: dict = field(repr=False)
    units: dict = field(repr=False)
    long_names: dict = field(repr=False)
    attrs: dict = field(repr=False)
    jet_width: float = float("nan")
    path: Path | None = None

    @classmethod
    def read(cls, path: str | Path) -> "Fields":
        """Read a ``fields.h5``."""
        from granjet.fields.h5io import read_field_attrs, read_fields

        x, y, data, attrs = read_fields(path)
        described = read_field_attrs(path)
        width = attrs.get("jet_width") or (attrs.get("run") or {}).get("jet_width")
        return cls(x=x, y=y, data=data,
                   units={k: described.get(k, ("", "1"))[1] for k in data},
                   long_names={k: described.get(k, (k, ""))[0] for k in data},
                   attrs=attrs, jet_width=float(width) if width else float("nan"),
                   path=Path(path))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except KeyError:
            raise KeyError(f"{name!r}: no such field; fields.h5 holds "
                           + ", ".join(sorted(self.data))) from None

    def __iter__(self):
        return iter(self.data)

    def __len__(self) -> int:
        return len(self.data)

    def __repr__(self) -> str:
        return (f"Fields({len(self.y)} x {len(self.x)} bins of {self.attrs.get('bin_size')} d,"
                f" D_jet = {self.jet_width:g} d: {', '.join(sorted(self.data))})")

    @property
    def x_jet(self) -> np.ndarray:
        """Bin centres x in D_jet."""
        return self.x / self.jet_width

    @property
    def y_jet(self) -> np.ndarray:
        """Bin centres y in D_jet."""
        return self.y / self.jet_width

    def to_xarray(self):
        """The fields as an :class:`xarray.Dataset` with dims (y, x) in d, coordinates
        ``x_jet``, ``y_jet`` in D_jet, and each variable's ``units`` and ``long_name``.

        Raises
        ------
        ImportError
            If xarray is not installed (it is optional: ``pip install xarray``).
        """
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("Fields.to_xarray needs xarray, which granjet does not "
                              "install by itself: pip install xarray (or "
                              "'granjet[xarray]')") from None
        coords = {
            "x": ("x", self.x, {"units": "d", "long_name": "bin centre x"}),
            "y": ("y", self.y, {"units": "d", "long_name": "bin centre y"}),
            "x_jet": ("x", self.x_jet, {"units": "D_jet", "long_name": "bin centre x"}),
            "y_jet": ("y", self.y_jet, {"units": "D_jet", "long_name": "bin centre y"}),
        }
        variables = {name: (("y", "x"), value,
                            {"units": self.units[name], "long_name": self.long_names[name]})
                     for name, value in self.data.items()}
        attrs = {k: v for k, v in self.attrs.items()
                 if isinstance(v, (str, int, float, np.number))}
        return xr.Dataset(variables, coords=coords, attrs=attrs)
