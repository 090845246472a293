"""jpscore plain-text trajectories (``ID FR X Y Z A B ANGLE COLOR``).

jpscore (JuPedSim's classic core) writes a comment header, then one row per agent and
frame::

    #description: jpscore (0.8.4)
    #count: 0
    #framerate: 16.00
    #geometry: geometry.xml
    #X,Y,Z: the agents coordinates (in metres)
    #ID	FR	X	Y	Z	A	B	ANGLE	COLOR
    1	0	3.30	3.33	0.00	0.18	0.25	-90.00	0

- Frame ``k`` is at ``k / framerate`` seconds.
- Units: metres unless the header says otherwise (``#unit: cm``, ``x/cm`` as PeTrack
  exports write, or ``in cm`` on the line about the coordinates); ``unit=`` overrides.
  PeTrack and PedPy text trajectories (``# framerate: 25fps``,
  ``# id frame x/cm y/cm z/cm``) share this layout.
- Columns are found by name in the ``#ID FR X Y ...`` line (extra columns such as
  ``V``, ``Vx`` are ignored); without that line the first four fields are ID FR X Y.
- Z, the ellipse (A, B, ANGLE) and COLOR are not read.
- Geometry: the jpscore geometry XML the header names (``#geometry: geometry.xml``,
  looked up as given, then beside the trajectory file; ``geometry=`` overrides) gives
  the walkable area (walls, crossings and transitions polygonized) and the obstacles.
  The name is kept in ``metadata["geometry_file"]``, the file read (None when it is not
  found) in ``metadata["geometry_read"]``.
- Split output: jpscore splits big runs into several files of consecutive frames, each
  with its own header and a running ``#count``. Siblings named ``<stem>_<n><suffix>``
  are read after the given file automatically; ``parts=`` takes an explicit list or a
  glob (relative to the file's folder) instead. Parts are ordered by ``#count`` (by
  ``<n>`` without it) and must hold consecutive frames.
- Rows may be frame by frame (jpscore) or agent by agent (PeTrack); an agent's frame
  going backwards is an error.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import shapely
from shapely import affinity

from replay.errors import LogError, place
from replay.simlog.rows import require_increasing_ticks, require_unique_rows, tracks_from_rows
from replay.simlog.table import read_table
from replay.simlog.tracks import Geometry, Tracks

NAME = "jpscore"
UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_HEAD_BYTES = 65536
_FRAMERATE = re.compile(r"^#\s*(?:framerate|fps)\s*[:=]?\s*([-+0-9.eE]+)", re.I | re.M)
_COUNT = re.compile(r"^#\s*count\s*[:=]\s*(\d+)", re.I | re.M)
_GEOMETRY = re.compile(r"^#\s*geometry\s*[:=]\s*(\S.*?)\s*$", re.I | re.M)
_UNIT_KEY = re.compile(r"^#\s*units?\s*[:=]\s*(m|cm|mm)\b", re.I | re.M)
_UNIT_SUFFIX = re.compile(r"\b[xy]\s*/\s*(m|cm|mm)\b", re.I)
# "in cm" only on a line about the coordinates: "#V: speed (in m/s)" says nothing of X.
_UNIT_TEXT = re.compile(
    r"^#.*(?:coordinat|\bx\s*[,:]).*?\bin\s+"
    r"(metres|meters|m|cm|centimet(?:re|er)s|mm)\b",
    re.I | re.M,
)
_SNIFF = (
    re.compile(rb"^#\s*framerate\s*[:=]", re.I | re.M),
    re.compile(rb"^#\s*ID\s+FR\s+X\s+Y", re.I | re.M),
)
_NUMBER_START = re.compile(rb"^[-+]?(\d|\.\d)")
# Names a column header may use for the four fields replay reads.
_ALIASES = {"id": ("id", "pid", "ped"), "frame": ("fr", "frame"), "x": ("x",), "y": ("y",)}


def sniff(path: Path, head: bytes) -> bool:
    """True for text with a ``#framerate:`` line or an ``#ID FR X Y`` column header whose
    first non-comment line is numbers (a named header line means a PedPy-style table)."""
    head = head.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if not any(p.search(head) for p in _SNIFF):
        return False
    for line in head.splitlines():
        text = line.strip()
        if text and not text.startswith(b"#"):
            return bool(_NUMBER_START.match(text))
    return True


def _head(path: Path) -> str:
    with open(path, "rb") as f:
        text = f.read(_HEAD_BYTES).decode("utf-8-sig", "replace")
    return text.replace("\r\n", "\n").replace("\r", "\n")


def _unit(head: str) -> float:
    for pattern in (_UNIT_KEY, _UNIT_SUFFIX, _UNIT_TEXT):
        found = pattern.search(head)
        if found:
            word = found.group(1).lower()
            return UNITS["cm" if word.startswith("c") else "mm" if word == "mm" else "m"]
    return 1.0


def _columns(head: str) -> tuple[tuple[int, ...], tuple[str, ...], int | None]:
    """Field indices of ID, FR, X, Y, all field names, and the field count, from the
    last ``#``-line naming ID and FR before the data (positional defaults without one)."""
    header = None
    for line in head.splitlines():
        if not line.startswith("#"):
            if line.strip():
                break
            continue
        words = [w.split("/")[0].lower() for w in re.split(r"[\s,;]+", line[1:].strip()) if w]
        if {"id", "fr"} <= set(words) or {"id", "frame"} <= set(words):
            header = words
    if header is None:
        return (0, 1, 2, 3), ("ID", "FR", "X", "Y"), None
    cols = []
    for key, aliases in _ALIASES.items():
        hits = [i for i, w in enumerate(header) if w in aliases]
        if not hits:
            raise LogError(
                f"no column {key.upper()} in the column header "
                f"({' '.join(header)}); expected ID FR X Y ..."
            )
        cols.append(hits[0])
    return tuple(cols), tuple(w.upper() for w in header), len(header)


def _framerate(head: str, path: Path, fps) -> float:
    if fps is not None:
        try:
            value = float(fps)
        except (TypeError, ValueError):
            value = float("nan")
    else:
        match = _FRAMERATE.search(head)
        if not match:
            raise LogError(
                f"{place(path)}: no '#framerate: <frames per second>' line in the "
                "header; add one or pass fps="
            )
        try:
            value = float(match.group(1))
        except ValueError:
            value = float("nan")
    if not np.isfinite(value) or value <= 0:
        raise LogError(
            f"{place(path)}: framerate {fps if fps is not None else match.group(1)!r}"
            " is not a positive number of frames per second"
        )
    return value


def _parts(path: Path, parts) -> list[Path]:
    if parts is None:
        pattern = re.compile(re.escape(path.stem) + r"_(\d+)" + re.escape(path.suffix) + "$")
        found = sorted(
            (int(m.group(1)), p) for p in path.parent.iterdir() if (m := pattern.match(p.name))
        )
        return [path] + [p for _, p in found]
    if isinstance(parts, str):
        found = sorted(path.parent.glob(parts))
        if not found:
            raise LogError(f"{place(path)}: no files match parts={parts!r} in {path.parent}")
        return found
    return [Path(p) for p in parts]


def _order(files: list[Path], heads: list[str]) -> list[int]:
    counts = [_COUNT.search(h) for h in heads]
    if all(counts):
        return sorted(range(len(files)), key=lambda i: int(counts[i].group(1)))
    return list(range(len(files)))


def _read_part(path: Path, head: str, scale: float, *, joined: bool):
    try:
        usecols, names, n_fields = _columns(head)
    except LogError as err:
        raise LogError(f"{place(path)}: {err}") from None
    values, lines = read_table(
        path, usecols=usecols, names=[names[c] for c in usecols], n_fields=n_fields
    )
    # Per agent: jpscore writes frame by frame, PeTrack exports agent by agent.
    require_increasing_ticks(
        values[:, 1], source=str(path), rows=lines, what="frame", agents=values[:, 0]
    )
    if joined:  # parts hold disjoint frames: a repeat can only be within one part
        require_unique_rows(values[:, 1], values[:, 0], source=str(path), rows=lines)
    return values[:, 0], values[:, 1], values[:, 2:4] * scale, lines


def _segments(element, where: str) -> list:
    """Line strings of the ``<vertex px= py=>`` children of each given element."""
    lines = []
    for poly in element:
        try:
            points = [(float(v.attrib["px"]), float(v.attrib["py"])) for v in poly.iter("vertex")]
        except (KeyError, ValueError) as err:
            raise LogError(
                f"{where}: expected vertices with numeric px and py, got "
                f"{[v.attrib for v in poly.iter('vertex')][:2]} ({err})"
            ) from None
        if len(points) >= 2:
            lines.append(shapely.LineString(points))
    return lines


def _faces(lines: list) -> list:
    """Polygons enclosed by line strings (noded first: walls meet at arbitrary points)."""
    if not lines:
        return []
    noded = shapely.get_parts(shapely.node(shapely.union_all(lines)))
    return list(shapely.get_parts(shapely.polygonize(noded)))


def read_geometry(path) -> Geometry:
    """Walkable area and obstacles of a jpscore geometry XML file (metres).

    Walls (subroom ``polygon`` elements), crossings and transitions are polygonized into
    the walkable area; each ``obstacle``'s polygons into one obstacle polygon.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise LogError(f"{place(path, err.position[0])}: not valid XML ({err})") from None
    except OSError as err:
        raise LogError(f"{place(path)}: cannot read geometry ({err.strerror})") from None
    where = place(path)
    scale = UNITS.get(root.attrib.get("unit", "m").lower(), 1.0)
    walls = _segments(root.iter("polygon"), where)  # walls and obstacle outlines
    doors = _segments([*root.iter("crossing"), *root.iter("transition")], where)
    obstacles = []
    for obstacle in root.iter("obstacle"):
        outline = _segments(obstacle.iter("polygon"), where)
        obstacles.extend(_faces(outline))
    obstacle_area = shapely.union_all(obstacles) if obstacles else None
    cells = _faces(walls + doors)
    # Obstacle outlines are walls too: their own faces are holes, not walkable cells.
    walkable = shapely.union_all(
        [
            c
            for c in cells
            if obstacle_area is None or not obstacle_area.contains(c.representative_point())
        ]
    )
    transform = (
        (lambda g: affinity.scale(g, scale, scale, origin=(0, 0)))
        if scale != 1.0
        else (lambda g: g)
    )
    return Geometry(
        walkable=None if walkable.is_empty else transform(walkable),
        obstacles=tuple(transform(o) for o in obstacles),
    )


def _find_geometry(path: Path, head: str, geometry) -> Path | None:
    if geometry is not None:
        return Path(geometry)
    named = _GEOMETRY.search(head)
    if not named:
        return None
    given = Path(named.group(1))
    for candidate in (given, path.parent / given, path.parent / given.name):
        if candidate.is_file():
            return candidate
    return None


def read(
    path: Path, *, fps: float | None = None, unit: str | None = None, parts=None, geometry=None
) -> Tracks:
    """Read jpscore TXT trajectories (one file or all its parts).

    Parameters
    ----------
    path : pathlib.Path
        The (first) trajectory file.
    fps : float, optional
        Frames per second, overriding the header's ``#framerate``.
    unit : {'m', 'cm', 'mm'}, optional
        Unit of X and Y, overriding what the header says (metres by default).
    parts : str or list of path-like, optional
        A glob or list of the files to read; by default the file and its
        ``<stem>_<n><suffix>`` siblings.
    geometry : path-like, optional
        The jpscore geometry XML; by default the one the header names, when found.

    Returns
    -------
    Tracks
        No actions (all -1, empty vocabulary); ``metadata`` has ``fps``, ``unit``,
        ``parts`` (file names in reading order), ``geometry_file`` (as the header names
        it) and ``geometry_read`` (the geometry file read, or None).
    """
    path = Path(path)
    if unit is not None and unit not in UNITS:
        raise LogError(f"{place(path)}: unknown unit {unit!r}; expected one of {', '.join(UNITS)}")
    files = _parts(path, parts)
    heads = [_head(f) for f in files]
    order = _order(files, heads)
    files, heads = [files[i] for i in order], [heads[i] for i in order]
    rates = [_framerate(h, f, fps) for f, h in zip(files, heads, strict=True)]
    if len(set(rates)) > 1:
        raise LogError(
            f"{place(files[rates.index(rates[-1])])}: framerate {rates[-1]:g} "
            f"differs from {place(files[0])} ({rates[0]:g}); parts must agree"
        )
    columns, last = [], None
    for f, h in zip(files, heads, strict=True):
        scale = UNITS[unit] if unit else _unit(h)
        ids, frames, xy, lines = _read_part(f, h, scale, joined=len(files) > 1)
        if last is not None and frames[0] <= last[0]:
            raise LogError(
                f"{place(f, int(lines[0]))}: part starts at frame {frames[0]:.0f}, "
                f"expected frames after {last[0]:.0f} where {last[1]} ends"
            )
        last = (frames[-1], place(f))
        columns.append((ids, frames, xy, lines))
    ids, frames, xy, lines = (np.concatenate(c) for c in zip(*columns, strict=True))
    geometry_path = _find_geometry(path, heads[0], geometry)
    tracks = tracks_from_rows(
        frames,
        ids,
        xy,
        tick_seconds=1.0 / rates[0],
        source=str(path),
        format=NAME,
        rows=lines if len(files) == 1 else None,
        geometry=read_geometry(geometry_path) if geometry_path else None,
    )
    named = _GEOMETRY.search(heads[0])
    tracks.metadata.update(
        fps=rates[0],
        unit=unit or _unit_name(heads[0]),
        parts=[f.name for f in files],
        geometry_file=named.group(1) if named else None,
        geometry_read=str(geometry_path) if geometry_path else None,
    )
    return tracks


def _unit_name(head: str) -> str:
    return {v: k for k, v in UNITS.items()}[_unit(head)]
