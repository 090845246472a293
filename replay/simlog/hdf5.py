"""HDF5 trajectories: the Pedestrian Dynamics Data Archive layout (read by PedPy) and the
files JuPedSim's ``Hdf5TrajectoryWriter`` writes.

Every layout has one dataset ``/trajectory`` of compound rows with (at least) the fields
``id``, ``frame``, ``x``, ``y`` -- integers, integers, numbers -- and optionally ``z``:

- **Data archive** (``ped.fz-juelich.de/da``): ``id, frame, x, y, z`` as int64, int64,
  float64 x3; the dataset's attribute ``fps``; one attribute per column describing it
  (its unit); root attributes ``wkt_geometry`` (the walkable area), ``file_version``,
  ``experiment_title``, ``run_name`` and others.
- **JuPedSim, schema 1**: ``frame, id`` (uint32), ``x, y, z, ox, oy`` (float64), ``fps`` on
  the dataset and the root, ``column_units`` (JSON) on the dataset, ``wkt_geometry`` at
  the root, gzip-compressed.
- **JuPedSim, schema 2**: ``frame, id`` (uint64), ``x, y, z`` (float32), ``region_id``; no
  ``fps`` but the root's ``dt`` and ``every_nth_frame`` (fps = 1 / (dt * n)); the
  geometry as ``/regions`` rows of WKT; compressed with Zstd, an HDF5 filter h5py reads
  only with ``hdf5plugin`` installed (``pip install replay[zstd]``).

Frame ``k`` is at ``k / fps``; ``fps=`` overrides (and is required where the file has no
rate). Positions are metres unless the x column's description names another unit
(``[cm]``, ``in cm``, ``centimetre``); ``unit=`` overrides. z is read for its range only
(``metadata["z_range"]``). The walkable area is ``wkt_geometry``, else the union of the
``/regions`` (or ``/geometry/wkt``) WKT rows. The file is opened read-only.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import shapely

from replay.errors import LogError, echo, place
from replay.simlog.options import option_hint
from replay.simlog.rows import tracks_from_rows
from replay.simlog.tracks import Geometry, Tracks

NAME = "hdf5"
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_MAGIC = b"\x89HDF\r\n\x1a\n"
_FIELDS = ("id", "frame", "x", "y")
# Root attributes kept in metadata (whatever a file has of them).
_ATTRIBUTES = (
    "file_version",
    "experiment_title",
    "run_name",
    "producer",
    "producer_version",
    "schema_version",
)
_UNIT_WORDS = (
    (re.compile(r"\[\s*mm\s*\]|\(\s*mm\s*\)|\bin\s+mm\b|millimet", re.I), "mm"),
    (re.compile(r"\[\s*cm\s*\]|\(\s*cm\s*\)|\bin\s+cm\b|centimet", re.I), "cm"),
    (re.compile(r"\[\s*m\s*\]|\(\s*m\s*\)|\bin\s+m\b|\bmet(?:re|er)s?\b", re.I), "m"),
)
_ZSTD = 32015


def sniff(path: Path, head: bytes) -> bool:
    """True for an HDF5 file (its signature at byte 0); ``read`` says what it lacks."""
    return head.startswith(_MAGIC)


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.size == 1:
        return _text(value.item())
    return str(value)


def _number(value, what: str, where: str) -> float:
    try:
        number = float(np.asarray(value).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        number = float("nan")
    if not np.isfinite(number) or number <= 0:
        raise LogError(f"{where}: {what} is {echo(_text(value))}; expected a positive number")
    return number


def _frame_rate(ds, root, fps, where: str) -> float:
    if fps is not None:
        return _number(fps, "fps", where)
    for attrs, name in ((ds.attrs, "/trajectory"), (root.attrs, "the root")):
        if "fps" in attrs:
            return _number(attrs["fps"], f"the fps attribute of {name}", where)
    if "dt" in root.attrs:  # JuPedSim schema 2: the step and how many steps a frame is
        dt = _number(root.attrs["dt"], "the root attribute dt", where)
        every = _number(root.attrs.get("every_nth_frame", 1), "every_nth_frame", where)
        return 1.0 / (dt * every)
    raise LogError(
        f"{where}: no frame rate: /trajectory has no 'fps' attribute (nor the root 'fps' or "
        "'dt'); " + option_hint("fps", 25)
    )


def _unit(ds, unit, where: str) -> str:
    if unit is not None:
        if unit not in UNITS:
            raise LogError(
                f"{where}: unknown unit {echo(unit)}; expected one of {', '.join(UNITS)}"
            )
        return unit
    texts = []
    if "x" in ds.attrs:
        texts.append(_text(ds.attrs["x"]))
    if "column_units" in ds.attrs:  # JuPedSim schema 1: {"x": "m", ...}
        try:
            declared = json.loads(_text(ds.attrs["column_units"])).get("x")
        except (ValueError, AttributeError):
            declared = None
        if declared in UNITS:
            return declared
    for text in texts:
        for pattern, name in _UNIT_WORDS:
            if pattern.search(text):
                return name
    return "m"


def _check_fields(ds, where: str) -> None:
    dtype = ds.dtype
    if dtype.names is None:
        raise LogError(
            f"{where}: /trajectory holds {dtype} values; expected compound rows with "
            f"fields {', '.join(_FIELDS)}"
        )
    missing = [f for f in _FIELDS if f not in dtype.names]
    if missing:
        raise LogError(
            f"{where}: /trajectory has no field {', '.join(missing)}; expected "
            f"{', '.join(_FIELDS)} (found {', '.join(dtype.names)})"
        )
    for name in dtype.names:
        if name not in (*_FIELDS, "z"):
            continue
        kind = dtype.fields[name][0].kind
        want = "iu" if name in ("id", "frame") else "iuf"
        if kind not in want or dtype.fields[name][0].shape:
            expected = "an integer" if name in ("id", "frame") else "a number"
            raise LogError(
                f"{where}: /trajectory field {name} has dtype {dtype.fields[name][0]}; "
                f"expected {expected}"
            )


def _check_filters(ds, where: str) -> None:
    """Refuse, with what to install, data compressed with a filter h5py lacks."""
    import h5py

    plist = ds.id.get_create_plist()
    codes = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
    missing = [c for c in codes if not h5py.h5z.filter_avail(c)]
    if missing:
        try:  # registers Zstd, Blosc, LZ4, ... with HDF5 when it is installed
            import hdf5plugin  # noqa: F401
        except ImportError:
            pass
        missing = [c for c in missing if not h5py.h5z.filter_avail(c)]
    if missing:
        what = "Zstd (HDF5 filter 32015)" if missing[0] == _ZSTD else f"HDF5 filter {missing[0]}"
        raise LogError(
            f"{where}: /trajectory is compressed with {what}, which h5py reads only with "
            "the hdf5plugin package; install it (pip install hdf5plugin, or replay[zstd])"
        )


def _walkable(f, where: str):
    wkts = []
    if "wkt_geometry" in f.attrs:
        wkts = [("the root attribute wkt_geometry", f.attrs["wkt_geometry"])]
    else:
        for name in ("regions", "geometry/wkt"):
            if name in f:
                rows = f[name][()]
                values = rows["wkt"] if rows.dtype.names and "wkt" in rows.dtype.names else rows
                wkts = [(f"/{name} row {i}", w) for i, w in enumerate(np.ravel(values), 1)]
                break
    shapes = []
    for what, wkt in wkts:
        try:
            shapes.append(shapely.from_wkt(_text(wkt)))
        except (shapely.errors.GEOSException, TypeError) as err:
            raise LogError(
                f"{where}: {what}: expected WKT of the walkable area, got "
                f"{echo(_text(wkt))} ({err})"
            ) from None
    return shapely.union_all(shapes) if shapes else None


def read(path: Path, *, fps: float | None = None, unit: str | None = None) -> Tracks:
    """Read an HDF5 trajectory file (data archive or JuPedSim layout).

    Parameters
    ----------
    path : pathlib.Path
    fps : float, optional
        Frames per second, overriding the file's (required where it has none).
    unit : {'m', 'cm', 'mm'}, optional
        Unit of x, y and z, overriding the column description.

    Returns
    -------
    Tracks
        No actions; ``metadata`` has ``fps``, ``unit``, ``z_range`` ((min, max) metres,
        or None without z) and the root attributes ``file_version``,
        ``experiment_title``, ``run_name``, ``producer``, ``producer_version``,
        ``schema_version`` the file has.
    """
    import h5py

    path = Path(path)
    where = place(path)
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise LogError(f"{where}: cannot open as HDF5 ({err})") from None
    with f:
        if "trajectory" not in f or not isinstance(f["trajectory"], h5py.Dataset):
            found = ", ".join(sorted(f.keys())) or "nothing"
            raise LogError(
                f"{where}: no dataset /trajectory; expected the data archive or JuPedSim "
                f"layout (found {found})"
            )
        ds = f["trajectory"]
        _check_fields(ds, where)
        rate = _frame_rate(ds, f, fps, where)
        unit = _unit(ds, unit, where)
        _check_filters(ds, where)
        try:
            data = ds[()]
        except OSError as err:
            raise LogError(f"{where}: cannot read /trajectory ({err})") from None
        walkable = _walkable(f, where)
        attributes = {k: _text(f.attrs[k]) for k in _ATTRIBUTES if k in f.attrs}
    if data.ndim != 1:
        raise LogError(f"{where}: /trajectory has shape {data.shape}; expected one row a record")
    scale = UNITS[unit]
    xy = np.stack([data["x"], data["y"]], axis=1).astype(np.float64) * scale
    z = data["z"].astype(np.float64) * scale if "z" in data.dtype.names else None
    tracks = tracks_from_rows(
        data["frame"],
        data["id"],
        xy,
        tick_seconds=1.0 / rate,
        geometry=Geometry(walkable=walkable) if walkable is not None else None,
        source=str(path),
        format=NAME,
        rows=np.arange(1, data.shape[0] + 1),
    )
    tracks.metadata.update(
        fps=rate,
        unit=unit,
        z_range=(float(z.min()), float(z.max())) if z is not None and z.size else None,
        **attributes,
    )
    return tracks
