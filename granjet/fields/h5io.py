"""fields.h5: every coarse-grained field on its bin grid, with its provenance.

Layout (all in the root group, so netCDF-4 readers such as
``xarray.open_dataset(path, engine="h5netcdf")`` see one flat dataset):

* ``x`` (nx,), ``y`` (ny,): bin centres in d, HDF5 dimension scales;
  ``block`` (blocks,): block index, a dimension scale too.
* one float64 dataset of shape (ny, nx) per field, dims (y, x), NaN where masked, with
  ``long_name`` and ``units`` attributes; integer (0/1) masks such as ``valid``.
* ``sums_<name>`` (blocks, ny, nx): the raw per-block sums (:data:`granjet.fields.coarse.SUMS`),
  from which any field or error bar can be recomputed; ``frames_per_block`` (blocks,).
* root attributes: ``config_toml``, ``config`` (JSON), ``seed``, ``versions`` (JSON),
  plus whatever the caller adds (scalars, or JSON strings for dicts).

Files are written to a temporary name in the same directory and renamed, so a crash
never leaves a half-written fields.h5.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from granjet.files import atomic_file
from granjet.errors import InputFileError
from granjet.fields.coarse import SUMS

FORMAT_VERSION = 1


def write_fields(path, x, y, fields: dict, *, block_sums: dict | None = None,
                 frames_per_block=None, attrs: dict | None = None,
                 field_attrs: dict | None = None) -> Path:
    """Write fields on a grid, atomically.

    Parameters
    ----------
    path : path
        Output file (conventionally ``<run_dir>/fields.h5``).
    x, y : ndarray, shape (nx,), (ny,)
        Bin centres, in d.
    fields : dict of str -> ndarray, shape (ny, nx)
        Boolean arrays are stored as int8 (0/1); others as float64.
    block_sums : dict of str -> ndarray, shape (blocks, ny, nx), optional
        Stored as ``sums_<name>``.
    frames_per_block : ndarray, shape (blocks,), optional
    attrs : dict, optional
        Root attributes; dicts and lists are stored as JSON strings.
    field_attrs : dict of str -> (long_name, units), optional

    Returns
    -------
    Path
    """
    path = Path(path)
    x, y = np.asarray(x, float), np.asarray(y, float)
    shape = (len(y), len(x))
    with atomic_file(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["granjet_fields_format"] = FORMAT_VERSION
            f.attrs["length_unit"] = "d"  # callers may say more (analysis does)
            for name, value in (attrs or {}).items():
                f.attrs[name] = _attr(value)
            sx = f.create_dataset("x", data=x)
            sy = f.create_dataset("y", data=y)
            for ds, what in ((sx, "bin centre x, in mean grain diameters d"),
                             (sy, "bin centre y, in mean grain diameters d")):
                ds.attrs["long_name"], ds.attrs["units"] = what, "d"
            sx.make_scale("x")
            sy.make_scale("y")
            for name, value in fields.items():
                arr = np.asarray(value)
                if arr.shape != shape:
                    raise ValueError(f"field {name}: shape {arr.shape}, grid is {shape}")
                arr = arr.astype(np.int8) if arr.dtype == bool else arr.astype(float)
                ds = f.create_dataset(name, data=arr, compression="gzip", compression_opts=4)
                ds.dims[0].attach_scale(sy)
                ds.dims[1].attach_scale(sx)
                long_name, units = (field_attrs or {}).get(name, (name, "1"))
                ds.attrs["long_name"], ds.attrs["units"] = long_name, units
            if block_sums:
                nb = len(next(iter(block_sums.values())))
                sb = f.create_dataset("block", data=np.arange(nb))
                sb.attrs["long_name"] = "block of consecutive frames"
                sb.make_scale("block")
                for name, value in block_sums.items():
                    ds = f.create_dataset(f"sums_{name}", data=np.asarray(value, float),
                                          compression="gzip", compression_opts=4)
                    for axis, scale in enumerate((sb, sy, sx)):
                        ds.dims[axis].attach_scale(scale)
                    ds.attrs["long_name"] = f"raw sum of {name} over grains and frames"
                if frames_per_block is not None:
                    ds = f.create_dataset("frames_per_block",
                                          data=np.asarray(frames_per_block, np.int64))
                    ds.dims[0].attach_scale(sb)
    return path


def _attr(value):
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value)
    if value is None:
        return "null"
    return value


def read_fields(path) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """Read a fields.h5 back.

    Returns
    -------
    x, y : ndarray
        Bin centres, in d.
    fields : dict of str -> ndarray, shape (ny, nx)
        Every (y, x) dataset; int8 masks come back as bool.
    attrs : dict
        Root attributes; JSON strings are decoded.

    Raises
    ------
    InputFileError
        If the file is missing or not a granjet fields file.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(f"fields file {path}: not found (run `granjet analyze` first)")
    try:
        with h5py.File(path, "r") as f:
            if "granjet_fields_format" not in f.attrs:
                raise InputFileError(f"fields file {path}: not a granjet fields.h5 (no "
                                     "granjet_fields_format attribute)")
            missing = [n for n in ("x", "y") if not isinstance(f.get(n), h5py.Dataset)]
            if missing:
                raise InputFileError(f"fields file {path}: no dataset {', '.join(missing)}; "
                                     "truncated or not written by granjet")
            x, y = f["x"][()], f["y"][()]
            fields = {}
            for name, ds in f.items():
                if name in ("x", "y") or not isinstance(ds, h5py.Dataset) \
                        or ds.shape != (len(y), len(x)):
                    continue
                arr = ds[()]
                fields[name] = arr.astype(bool) if arr.dtype == np.int8 else arr
            attrs = {k: _decode(v) for k, v in f.attrs.items()}
    except OSError as exc:
        raise InputFileError(f"fields file {path}: cannot be read: truncated, corrupt or not "
                             f"HDF5 ({exc})") from None
    except (KeyError, ValueError, TypeError, RuntimeError) as exc:
        # h5py raises these for damaged objects inside a file that opens
        raise InputFileError(f"fields file {path}: corrupt ({type(exc).__name__}: {exc})") \
            from None
    return x, y, fields, attrs


def read_field_attrs(path) -> dict[str, tuple[str, str]]:
    """``(long_name, units)`` of every dataset of a fields.h5 (as ``field_attrs`` of
    :func:`write_fields`); read after :func:`read_fields` has checked the file."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, ds in f.items():
            if isinstance(ds, h5py.Dataset):
                out[name] = (str(_decode(ds.attrs.get("long_name", name))),
                             str(_decode(ds.attrs.get("units", "1"))))
    return out


def _decode(value):
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and (value[:1] in ("{", "[") or value == "null"):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def read_block_sums(path):
    """The raw per-block sums of a fields.h5, for error bars of anything derived.

    Returns
    -------
    sums : ndarray, shape (blocks, len(granjet.fields.SUMS), ny, nx), or None
        In the order of :data:`granjet.fields.coarse.SUMS` (the first eleven only, for a file
        written before the local-fit moments); None if the file holds no block sums.
    frames_per_block : ndarray, shape (blocks,), or None
    """
    with h5py.File(path, "r") as f:
        names = [n for n in SUMS if f"sums_{n}" in f]
        if not names or "frames_per_block" not in f:
            return None, None
        if names != list(SUMS[:len(names)]):
            return None, None  # a gap: not a layout derive() can read
        sums = np.stack([f[f"sums_{n}"][()] for n in names], axis=1)
        return sums, f["frames_per_block"][()]
