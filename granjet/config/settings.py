"""One validated configuration for a granjet run.

A config is a frozen tree of dataclasses loaded from TOML. Lengths are in mean grain
diameters d, speeds in the jet speed U0, times in D_tar/U0 unless a field says
otherwise. The sections ``jet``, ``target``, ``grains``, ``domain``, ``time`` and the
``seed`` identify a run (they set its physics); ``run``, ``output`` and ``analysis`` say
how it is run and analysed.

Every unknown key, wrong type and out-of-range value raises :class:`ConfigError` naming
the dotted key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from granjet.config import shipped
from granjet.config.contact import contact
from granjet.config.shipped import EXAMPLES
from granjet.errors import ConfigError, InputFileError

#: the DEM engines ``run.engine`` may name (granjet.engines holds a runner for each)
ENGINES = ("lammps", "liggghts")

#: the loosest jet packing allowed besides 0 (just jammed); the densest is the range's top
LOOSEST_PACKING = 0.70

#: the built-in default config (``granjet run`` with no CONFIG)
DEFAULT_CONFIG = EXAMPLES / "default.toml"


def _spec(default, doc, lo=None, hi=None, lo_open=False, hi_open=False, choices=None,
          recorded_at_default=True):
    """Field with a default, a docstring and the range it must lie in.

    ``recorded_at_default=False`` marks a setting added after runs were recorded without
    it: at its default it is left out of :meth:`Config.to_dict` (and so of config.toml,
    the decks' headers and the provenance), so that a config that does not use it writes
    the same bytes as before it existed.
    """
    return field(
        default=default,
        metadata=dict(doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices,
                      recorded_at_default=recorded_at_default),
    )


#: the jet's geometries (``jet.geometry``)
GEOMETRIES = ("planar", "axisymmetric")


@dataclass(frozen=True)
class Jet:
    width: float = _spec(20.0, "jet width D_jet/d (the diameter of an axisymmetric jet)",
                         lo=4.0, hi=2000.0)
    geometry: str = _spec(
        "planar", "planar (a 2D jet of disks onto a strip) or axisymmetric (a round 3D jet "
        "of spheres along y onto a coaxial disk of diameter D_tar)", choices=GEOMETRIES,
        recorded_at_default=False)
    packing_fraction: float = _spec(
        0.0, "area fraction of the jet's packing; 0: just jammed (random close packing, "
        "about 0.84 for these disks), else a looser packing in [0.70, 0.845)",
        lo=0.0, hi=0.845, hi_open=True)
    polydispersity: float = _spec(
        0.2, "diameters are uniform in [1-a, 1+a] d; this is a", lo=0.0, hi=0.5)
    tile_length: float = _spec(
        0.0, "length of the pieces the jet is fed in, in d (0: equal to the jet width)",
        lo=0.0, hi=4000.0)
    repeat_length: float = _spec(
        0.0, "length of jet after which the inflow repeats, in d (0: what enters during the "
        "averaging window, time.average x D_tar, so no block of frames sees another's "
        "disorder); rounded to a whole number of pieces", lo=0.0, hi=1e5)


@dataclass(frozen=True)
class Target:
    width_ratio: float = _spec(1.0, "target width D_tar/D_jet", lo=0.05, hi=20.0)
    kind: str = _spec("slip", "slip (frictionless) or stick (grains that touch it stop for good)",
                      choices=("slip", "stick"))
    thickness: float = _spec(4.0, "target thickness below its surface y = 0, in d",
                             lo=0.5, hi=1e4)


@dataclass(frozen=True)
class Grains:
    friction: float = _spec(0.2, "grain-grain Coulomb friction coefficient", lo=0.0, hi=10.0)
    restitution: float = _spec(0.9, "normal coefficient of restitution", lo=0.05, hi=1.0)
    max_overlap: float = _spec(
        0.005, "rigidity: the largest allowed overlap, in d; sets stiffness and time step",
        lo=1e-4, hi=0.05)
    steps_per_collision: float = _spec(
        25.0, "time steps per binary collision of the two lightest grains", lo=10.0, hi=1000.0)


@dataclass(frozen=True)
class Domain:
    upstream: float = _spec(
        4.0, "height of the free jet above the target, in D_jet: above it (the flux line) the "
        "jet is held rigid, so it must lie where the flow is undisturbed (Euler's pressure "
        "is 8e-4 p_max at 3 D_jet, 3e-5 at 4; the granular jet carries more: the feed's "
        "load is 2.4 % of the target force at 3 D_jet, 0.1 % at 4.5, for D_jet = 20 d)",
        lo=0.5, hi=50.0)
    side: float = _spec(
        1.25, "distance from the target edge to the domain's side, in D_jet", lo=0.25, hi=50.0)
    below: float = _spec(
        1.25, "depth of the domain below the target surface, in D_jet", lo=0.25, hi=50.0)
    gap: float = _spec(1.0, "initial gap between the jet front and the target, in d",
                       lo=0.0, hi=1e4)


@dataclass(frozen=True)
class Time:
    transient: float = _spec(7.0, "time discarded before averaging, in D_tar/U0",
                             lo=0.0, hi=1e5)
    average: float = _spec(8.0, "averaging window, in D_tar/U0 (the paper averages over 30)",
                           lo=0.0, hi=1e5, lo_open=True)


@dataclass(frozen=True)
class Output:
    dump_interval: float = _spec(0.1, "time between dump frames, in D_tar/U0",
                                 lo=0.0, hi=1e4, lo_open=True)
    checkpoint_interval: float = _spec(2.0, "time between checkpoints, in D_tar/U0",
                                       lo=0.0, hi=1e5, lo_open=True)
    log_interval: float = _spec(0.05, "time between ledger and progress updates, in D_tar/U0",
                                lo=0.0, hi=1e4, lo_open=True)
    fields: str = _spec(
        "dumps", "what the run keeps for the fields: dumps (a per-grain dump frame every "
        "dump_interval, coarse-grained after the run), insitu (no dumps: the LAMMPS driver "
        "bins the grains at those frames itself and keeps only the bins' raw sums, "
        "insitu.h5; no snapshot figure), or both",
        choices=("dumps", "insitu", "both"))
    dump_format: str = _spec(
        "text", "dump frames as LAMMPS text (dumps/dump.<step>.txt, ~115 B a grain), "
        "gzipped text (.txt.gz, ~40 B a grain; MDAnalysis reads it) or LAMMPS binary (.bin, "
        "128 B a grain: every value a full double, coarse-grained 4-6x faster than text by "
        "granjet's numpy reader; MDAnalysis cannot read it)",
        choices=("text", "gzip", "binary"))


@dataclass(frozen=True)
class Run:
    engine: str = _spec("lammps", "DEM engine", choices=ENGINES)
    ranks: int = _spec(1, "MPI ranks", lo=1, hi=4096)


@dataclass(frozen=True)
class Analysis:
    bin_size: float = _spec(2.5, "side of the square coarse-graining bins, in d",
                            lo=0.1, hi=1e3, lo_open=True)
    min_samples: int = _spec(20, "bins with fewer grain samples than this are masked",
                             lo=1, hi=10**9)
    fold: bool = _spec(True, "fold the two halves (x -> -x) into a half jet")
    blocks: int = _spec(4, "blocks of frames for block-average error bars", lo=2, hi=1000)


@dataclass(frozen=True)
class Config:
    seed: int = _spec(12347, "random seed of the packing and the engine", lo=1, hi=2**31 - 1)
    jet: Jet = field(default_factory=Jet)
    target: Target = field(default_factory=Target)
    grains: Grains = field(default_factory=Grains)
    domain: Domain = field(default_factory=Domain)
    time: Time = field(default_factory=Time)
    output: Output = field(default_factory=Output)
    run: Run = field(default_factory=Run)
    analysis: Analysis = field(default_factory=Analysis)

    # -- derived quantities, all in d and U0 ---------------------------------------
    @property
    def target_width(self) -> float:
        """D_tar in d."""
        return self.jet.width * self.target.width_ratio

    @property
    def time_unit(self) -> float:
        """D_tar/U0 in d/U0: the unit of every configured duration."""
        return self.target_width

    @property
    def tile_length(self) -> float:
        return self.jet.tile_length or self.jet.width

    @property
    def repeat_length(self) -> float:
        """Length of jet after which the inflow repeats, in d (before rounding to pieces)."""
        return self.jet.repeat_length or self.time.average * self.target_width

    @property
    def jet_repeat_length(self) -> float:
        """The period of the jet's packing, in d: a whole number (>= 1) of pieces."""
        pieces = max(1, round(self.repeat_length / self.tile_length))
        return pieces * self.tile_length

    @property
    def box(self) -> tuple[float, float, float, float]:
        """(xlo, xhi, ylo, yhi) of the simulation box, in d."""
        half = 0.5 * self.target_width + self.domain.side * self.jet.width
        ylo = -self.domain.below * self.jet.width
        yhi = self.domain.gap + self.domain.upstream * self.jet.width + self.tile_length
        return (-half, half, ylo, yhi)

    @property
    def axisymmetric(self) -> bool:
        """Whether the jet is round (3D spheres on a disk) rather than planar."""
        return self.jet.geometry == "axisymmetric"

    def to_dict(self) -> dict[str, Any]:
        """The settings as a nested dict; a setting marked ``recorded_at_default=False``
        is left out at its default (see :func:`_spec`)."""
        data = dataclasses.asdict(self)
        for name, cls in _SECTION_CLASSES.items():
            for f in dataclasses.fields(cls):
                if (not f.metadata["recorded_at_default"]
                        and data[name].get(f.name) == f.default):
                    del data[name][f.name]
        return data

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())

    def replace(self, **changes: Any) -> "Config":
        """A copy with dotted keys changed, validated: ``cfg.replace(**{"run.ranks": 2})``.

        Raises
        ------
        ConfigError
            For an unknown key or a value out of range, naming the key.
        """
        data = self.to_dict()
        for key, value in changes.items():
            node = data
            *head, last = key.split(".")
            for k, part in enumerate(head):
                if part not in node or not isinstance(node[part], dict):
                    where = ".".join(head[:k + 1])
                    raise ConfigError(f"{key}: unknown setting ({where} is not a section; "
                                      "sections: " + ", ".join(_SECTION_CLASSES) + ")")
                node = node[part]
            node[last] = value
        return from_dict(data)

    @classmethod
    def load(cls, source=None) -> "Config":
        """A validated config from a TOML file, the name of a shipped example
        (``"small"``; :func:`granjet.examples` lists them), or None: the built-in default."""
        return load(source)

    def validate(self) -> "Config":
        """Check every setting and how they fit together; return self.

        A config from :meth:`load` or :meth:`replace` is already checked; one built by
        hand (``Config(seed=0)``) is not until this is called.

        Raises
        ------
        ConfigError
            Naming the first bad setting, its value and what is allowed.
        """
        from_dict(self.to_dict())
        return self


_SECTION_CLASSES = {
    "jet": Jet, "target": Target, "grains": Grains, "domain": Domain, "time": Time,
    "output": Output, "run": Run, "analysis": Analysis,
}


def _allowed(meta) -> str:
    if meta["choices"]:
        return "must be one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    left = "(" if meta["lo_open"] else "["
    right = ")" if meta["hi_open"] else "]"
    return f"must be in {left}{lo:g}, {hi:g}{right}"


def setting(key: str) -> dataclasses.Field:
    """The field of the dotted setting ``key`` (``"target.width_ratio"``): its default,
    and in ``.metadata`` its doc and allowed range or choices, stated only there."""
    section, _, name = key.partition(".")
    fields = {f.name: f for f in dataclasses.fields(_SECTION_CLASSES[section])}
    return fields[name]


def allowed(key: str) -> str:
    """What setting ``key`` allows, as the config's errors say it: ``must be in [0.05, 20]``."""
    return _allowed(setting(key).metadata)


def check(key: str, value: Any) -> Any:
    """``value`` validated as setting ``key``; a ConfigError naming ``key`` if not allowed."""
    f = setting(key)
    return _check_value(key, value, _TYPES[f.type], f.metadata)


def _check_value(key: str, value: Any, ftype: type, meta) -> Any:
    shown = repr(value)
    if ftype is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {shown}: must be true or false")
        return value
    if ftype is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {shown}: must be a string; {_allowed(meta)}")
        if meta["choices"] and value not in meta["choices"]:
            raise ConfigError(f"{key} = {shown}: {_allowed(meta)}")
        return value
    if ftype is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and math.isfinite(value) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(f"{key} = {shown}: must be an integer; {_allowed(meta)}")
    elif ftype is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} = {shown}: must be a number; {_allowed(meta)}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{key} = {shown}: must be finite; {_allowed(meta)}")
    lo, hi = meta["lo"], meta["hi"]
    bad_lo = lo is not None and (value <= lo if meta["lo_open"] else value < lo)
    bad_hi = hi is not None and (value >= hi if meta["hi_open"] else value > hi)
    if bad_lo or bad_hi:
        raise ConfigError(f"{key} = {shown}: {_allowed(meta)}")
    return value


_TYPES = {"float": float, "int": int, "str": str, "bool": bool}


def _build(cls, data: dict, prefix: str):
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        key = f"{prefix}{unknown[0]}"
        raise ConfigError(
            f"{key}: unknown setting; allowed in [{prefix.rstrip('.') or 'top level'}]: "
            + ", ".join(sorted(fields)))
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        key = f"{prefix}{name}"
        if name in _SECTION_CLASSES:
            if not isinstance(value, dict):
                raise ConfigError(f"{key} = {value!r}: must be a table [{name}]")
            kwargs[name] = _build(_SECTION_CLASSES[name], value, f"{key}.")
        else:
            kwargs[name] = _check_value(key, value, _TYPES[f.type], f.metadata)
    return cls(**kwargs)


def from_dict(data: dict) -> Config:
    """Validate a nested dict (as read from TOML) into a :class:`Config`."""
    cfg = _build(Config, data, "")
    _check_consistency(cfg)
    return cfg


def _check_consistency(cfg: Config) -> None:
    """Checks that involve more than one setting."""
    xlo, xhi, ylo, yhi = cfg.box
    if cfg.jet.width > xhi - xlo:
        raise ConfigError(
            f"jet.width = {cfg.jet.width:g}: the jet must fit in the domain, whose width is "
            f"{xhi - xlo:g} d; increase domain.side")
    if cfg.output.dump_interval > cfg.time.average:
        raise ConfigError(
            f"output.dump_interval = {cfg.output.dump_interval:g}: must not exceed "
            f"time.average = {cfg.time.average:g}, or the averaging window holds no frame")
    if cfg.output.log_interval > cfg.output.dump_interval:
        raise ConfigError(
            f"output.log_interval = {cfg.output.log_interval:g}: must not exceed "
            f"output.dump_interval = {cfg.output.dump_interval:g}")
    if cfg.analysis.bin_size > 0.5 * cfg.jet.width:
        raise ConfigError(
            f"analysis.bin_size = {cfg.analysis.bin_size:g}: must be at most half the jet "
            f"width ({0.5 * cfg.jet.width:g} d)")
    phi = cfg.jet.packing_fraction
    if 0.0 < phi < LOOSEST_PACKING:
        densest = setting("jet.packing_fraction").metadata["hi"]
        raise ConfigError(
            f"jet.packing_fraction = {phi:g}: must be 0 (just jammed) or in "
            f"[{LOOSEST_PACKING:g}, {densest:g})")
    if cfg.tile_length < 10.0:
        raise ConfigError(
            f"jet.tile_length = {cfg.jet.tile_length:g}: the packing tile must be at least "
            "10 d long (0 picks the jet width)")
    frames = cfg.time.average / cfg.output.dump_interval
    if frames < cfg.analysis.blocks:
        raise ConfigError(
            f"analysis.blocks = {cfg.analysis.blocks}: must be at most the number of frames "
            f"in the averaging window, time.average / output.dump_interval = {int(frames)}; "
            "need at least one frame per block")
    depth = cfg.domain.below * cfg.jet.width
    if cfg.target.thickness >= depth:
        raise ConfigError(
            f"target.thickness = {cfg.target.thickness:g}: must be less than the depth of the "
            f"domain below the target, domain.below x jet.width = {depth:g} d, or the target "
            "pokes out of the box bottom; thin the target or increase domain.below")
    length = cfg.time.transient + cfg.time.average
    if cfg.output.checkpoint_interval > length:
        raise ConfigError(
            f"output.checkpoint_interval = {cfg.output.checkpoint_interval:g}: must be at most "
            f"the run length, time.transient + time.average = {length:g}")
    if cfg.output.checkpoint_interval < cfg.output.log_interval:
        raise ConfigError(
            f"output.checkpoint_interval = {cfg.output.checkpoint_interval:g}: must be at "
            f"least output.log_interval = {cfg.output.log_interval:g} (checkpoints are taken "
            "between ledger updates)")
    step = contact(cfg).dt / cfg.time_unit
    if cfg.output.log_interval < step:
        raise ConfigError(
            f"output.log_interval = {cfg.output.log_interval:g}: must be at least one time "
            f"step, {step:.3g} D_tar/U0 (the time step follows from grains.max_overlap and "
            "grains.steps_per_collision)")
    if cfg.axisymmetric:
        _check_axisymmetric(cfg)
    if cfg.run.engine == "liggghts":
        # what LIGGGHTS cannot do: (dotted key, its value, what it must be, why)
        for key, value, must, why in (
                ("output.fields", cfg.output.fields, "dumps", "in-situ binning is done by "
                 "the LAMMPS driver; LIGGGHTS runs as a subprocess and writes dumps"),
                ("output.dump_format", cfg.output.dump_format, "text", "LIGGGHTS 3.8 from "
                 "Debian has no gzip support, and its binary dump has no column names"),
                ("run.ranks", cfg.run.ranks, 1, "LIGGGHTS 3.8 crashes under MPI when the feed "
                 "adds grains")):
            if value != must:
                raise ConfigError(
                    f"{key} = {value!r}: must be {must!r} with run.engine = 'liggghts' "
                    f"({why}); use {key.split('.')[1]} = {must!r} or run.engine = 'lammps'")


def _check_axisymmetric(cfg: Config) -> None:
    """What a round jet (jet.geometry = "axisymmetric") cannot do yet."""
    # (dotted key, its value, what it must be, why)
    for key, value, must, why in (
            ("jet.packing_fraction", cfg.jet.packing_fraction, 0.0, "the round jet's "
             "spheres are packed just jammed (random close packing, about 0.64); looser "
             "packings are made for disks only"),
            ("output.fields", cfg.output.fields, "dumps", "the in-situ binning is planar")):
        if value != must:
            raise ConfigError(
                f"{key} = {value!r}: must be {must!r} with jet.geometry = 'axisymmetric' "
                f"({why}); use {key.split('.')[1]} = {must!r} or jet.geometry = 'planar'")


def locate(source=None):
    """The config file ``source`` means: None is the built-in default, an existing file is
    itself, a bare name (``small``) is the shipped example of that name.

    Returns a :class:`~pathlib.Path`, or for a shipped example an
    :mod:`importlib.resources` Traversable (a Path in any ordinary install).
    """
    if source is None:
        return DEFAULT_CONFIG
    if not isinstance(source, (str, Path)):
        return source  # a Traversable: already located
    path = Path(source)
    if not path.exists() and not path.is_symlink() and len(path.parts) == 1:
        example = shipped.example_path(str(source))
        if example is not None:
            return example
    return path


def config_name(source=None) -> str:
    """The name a run of ``source`` gets by default (``runs/<name>``)."""
    return "default" if source is None else Path(str(source)).name.removesuffix(".toml")


def load(path=None) -> Config:
    """Load and validate a TOML config.

    Parameters
    ----------
    path : path, str or None
        A TOML file, the name of a shipped example (``"small"``; ``granjet examples``
        lists them), or None for the built-in default.
    """
    path = locate(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        if isinstance(path, Path) and path.is_symlink():
            raise InputFileError(f"config file {path}: not found (a dangling symbolic link "
                                 f"to {path.readlink()})") from None
        hint = ""
        if isinstance(path, Path) and len(path.parts) == 1:
            hint = ("; nor is it a shipped example (one of: "
                    + ", ".join(shipped.example_names()) + ")")
        raise InputFileError(f"config file {path}: not found{hint}") from None
    except IsADirectoryError:
        raise InputFileError(f"config file {path}: is a directory, expected a TOML file") from None
    except (PermissionError, OSError) as exc:
        raise InputFileError(f"config file {path}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputFileError(f"config file {path}: not a text file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"config file {path}: not valid TOML ({exc})") from None
    data.pop("slurm", None)  # how a sweep is submitted, not what runs (granjet.config.slurm)
    return from_dict(data)


def describe() -> str:
    """Every setting with its default, range and meaning, as commented TOML."""
    lines = []
    for f in dataclasses.fields(Config):
        if f.name not in _SECTION_CLASSES:
            lines.append(f"{f.name} = {f.default!r}  # {f.metadata['doc']}")
    for name, cls in _SECTION_CLASSES.items():
        lines.append(f"\n[{name}]")
        for f in dataclasses.fields(cls):
            value = tomli_w.dumps({"v": f.default}).split("=", 1)[1].strip()
            allowed = "" if _TYPES[f.type] is bool else f"; {_allowed(f.metadata)}"
            lines.append(f"{f.name} = {value}  # {f.metadata['doc']}{allowed}")
    return "\n".join(lines) + "\n"
