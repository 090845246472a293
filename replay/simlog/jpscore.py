"""jpscore plain-text trajectories (``ID FR X Y Z A B ANGLE COLOR``), and the PeTrack /
PedPy text layout that shares it, with or without a header.

jpscore (JuPedSim's classic core) writes a comment header, then one row per agent and
frame::

    #description: jpscore (0.8.4)
    #count: 0
    #framerate: 16.00
    #geometry: geometry.xml
    #X,Y,Z: the agents coordinates (in metres)
    #ID	FR	X	Y	Z	A	B	ANGLE	COLOR
    1	0	3.30	3.33	0.00	0.18	0.25	-90.00	0

- Frame ``k`` is at ``k / framerate`` seconds; ``fps=`` overrides the header's rate.
- Units: metres unless the header says otherwise (``#unit: cm``, ``x/cm`` as PeTrack
  exports write, or ``in cm`` on the line about the coordinates); ``unit=`` overrides.
  PeTrack and PedPy text trajectories (``# framerate: 25fps``,
  ``# id frame x/cm y/cm z/cm``) share this layout.
- Columns are found by name in the last ``#`` line naming an id and a frame column
  (aliases in :mod:`replay.simlog.columns`; extra columns such as ``V``, ``Vx`` are
  ignored). Without such a line the fields are taken by position, ``ID FR X Y [Z]``,
  and the file is refused if the first two read better the other way round (an ETH/UCY
  ``frame ped x y`` file); ``columns=frame,id,x,y`` names the fields in file order.
- A file of numbers with no header at all (PeTrack's and PedPy's bare ``id frame x y z``
  export) is recognised too: it carries no frame rate, so ``fps=`` is required, and no
  unit, so metres are assumed (``read_log`` warns when the motion says cm or mm).
- Z is read only for its range (``metadata["z_range"]``: ``read_log`` warns about a
  multi-storey log); the ellipse (A, B, ANGLE) and COLOR are not read.
- Geometry: the jpscore geometry XML the header names (``#geometry: geometry.xml``,
  looked up as given, then beside the trajectory file; ``geometry=`` overrides) gives
  the walkable area (walls, crossings and transitions polygonized), the obstacles, and
  the crossings and transitions as exits (doors left open). A named file that is not
  found is a ``LogWarning``. The name is kept in ``metadata["geometry_file"]``, the file
  read (None when it is not found) in ``metadata["geometry_read"]``.
- Two header lines glued into one (``#geometry: geometry.xml#ID: the agent ID``, seen in
  real jpscore output) are read as two, with a ``LogWarning``.
- Split output: jpscore splits big runs into several files of consecutive frames, each
  with its own header and a running ``#count``. Siblings named ``<stem>_<n><suffix>``
  are read after the given file automatically; ``parts=`` takes an explicit list or a
  glob (both relative to the file's folder) instead. Parts are ordered by ``#count``
  (by ``<n>`` without it) and must hold consecutive frames.
- Rows may be frame by frame (jpscore) or agent by agent (PeTrack); an agent's frame
  going backwards is an error.
"""

from __future__ import annotations

import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely
from shapely import affinity

from replay.errors import LogError, echo, place
from replay.simlog.columns import check_id_frame, find_roles, parse_columns, role
from replay.simlog.options import option_hint
from replay.simlog.rows import require_increasing_ticks, require_unique_rows, tracks_from_rows
from replay.simlog.table import read_table
from replay.simlog.tracks import Geometry, Tracks
from replay.simlog.validate import LogWarning

NAME = "jpscore"
PATH_OPTIONS = ("geometry",)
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
# A second header line glued to the end of the one before: "#geometry: g.xml#ID: ...".
_GLUED = re.compile(r"(?<=[^\s#])\s*(?=#\s*(?:[A-Za-z][\w ,]*:|ID\s+FR\b))", re.I)
_POSITIONAL = ("ID", "FR", "X", "Y", "Z")


def _numbers(line: bytes) -> bool:
    """True for a line of at least four whitespace-separated numbers."""
    fields = line.split()
    if len(fields) < 4:
        return False
    try:
        [float(f) for f in fields[:4]]
    except ValueError:
        return False
    return True


def sniff(path: Path, head: bytes) -> bool:
    """True for text with a ``#framerate:`` line or an ``#ID FR X Y`` column header whose
    first non-comment line is numbers (a named header line means a PedPy-style table),
    and for a bare table of numbers (``id frame x y z``, PeTrack's headerless export)."""
    head = head.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    declared = any(p.search(head) for p in _SNIFF)
    for line in head.splitlines():
        text = line.strip()
        if text and not text.startswith(b"#"):
            return bool(_NUMBER_START.match(text)) if declared else _numbers(text)
    return declared


def _head(path: Path) -> tuple[str, list[int]]:
    """The file's first 64 KiB as text with plain line ends and glued header lines split,
    and the numbers of the lines that were glued."""
    with open(path, "rb") as f:
        text = f.read(_HEAD_BYTES).decode("utf-8-sig", "replace")
    lines, glued = [], []
    for number, line in enumerate(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"), 1):
        if line.startswith("#") and _GLUED.search(line, 1):
            glued.append(number)
            lines.extend(_GLUED.split(line))
        else:
            lines.append(line)
    return "\n".join(lines), glued


def _unit(head: str) -> float:
    for pattern in (_UNIT_KEY, _UNIT_SUFFIX, _UNIT_TEXT):
        found = pattern.search(head)
        if found:
            word = found.group(1).lower()
            return UNITS["cm" if word.startswith("c") else "mm" if word == "mm" else "m"]
    return 1.0


def _header_words(head: str) -> tuple[list[str] | None, list[str]]:
    """Words of the last ``#`` line before the data naming an id and a frame column, and
    the fields of the first data line."""
    header, first = None, []
    for line in head.splitlines():
        if not line.startswith("#"):
            if line.strip():
                first = line.split()
                break
            continue
        words = [w for w in re.split(r"[\s,;]+", line[1:].strip()) if w]
        roles = {role(w)[0] for w in words}
        if {"id", "frame"} <= roles:
            header = words
    return header, first


def _layout(head: str, columns, where: str):
    """Field index of each of id, frame, x, y (and z), the field names for messages, the
    field count of a whole line (None: unknown), and whether the fields were taken by
    position (then the id/frame reading is checked against the motion)."""
    header, first = _header_words(head)
    if columns is not None:
        cols = parse_columns(columns, where=where)
        return cols, {c: k.upper() for k, c in cols.items()}, None, False
    if header is not None:
        cols = find_roles(header, where=where, found=" ".join(header))
        return cols, {i: w.upper() for i, w in enumerate(header)}, len(header), False
    n = len(first)
    cols = {k: i for i, k in enumerate(("id", "frame", "x", "y", "z")[: max(4, min(n, 5))])}
    return cols, dict(enumerate(_POSITIONAL)), None, True


def _framerate(head: str, path: Path, fps, *, named_columns: bool) -> float:
    text = fps
    if fps is not None:
        try:
            value = float(fps)
        except (TypeError, ValueError):
            value = float("nan")
    else:
        match = _FRAMERATE.search(head)
        if not match and not named_columns:
            raise LogError(
                f"{place(path)}: no frame rate: neither a '#framerate:' line nor a column "
                "header (a bare id frame x y z table, as PeTrack and PedPy export); "
                + option_hint("fps", 25)
            )
        if not match:
            raise LogError(
                f"{place(path)}: no '#framerate: <frames per second>' line in the "
                "header; add one or " + option_hint("fps", 16)
            )
        text = match.group(1)
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
    if not np.isfinite(value) or value <= 0:
        raise LogError(
            f"{place(path)}: framerate {text!r} is not a positive number of frames per second"
        )
    return value


def _parts(path: Path, parts) -> list[Path]:
    if parts is None:
        pattern = re.compile(re.escape(path.stem) + r"_(\d+)" + re.escape(path.suffix) + "$")
        numbered = sorted(
            (int(m.group(1)), p) for p in path.parent.iterdir() if (m := pattern.match(p.name))
        )
        return [path] + [p for _, p in numbered]
    if isinstance(parts, str):
        found = sorted(path.parent.glob(parts))
        if not found:
            raise LogError(f"{place(path)}: no files match parts={echo(parts)} in {path.parent}")
        return found
    return [path.parent / p for p in parts]


def _order(files: list[Path], heads: list[str]) -> list[int]:
    counts = [m.group(1) for h in heads if (m := _COUNT.search(h))]
    if len(counts) == len(heads):
        return sorted(range(len(files)), key=lambda i: int(counts[i]))
    return list(range(len(files)))


def _read_part(path: Path, head: str, layout, scale: float, *, joined: bool):
    """(ids, frames, xy in metres, z in metres or None, line numbers) of one file."""
    cols, names, n_fields = layout[:3]
    keys = [k for k in ("id", "frame", "x", "y", "z") if k in cols]
    values, lines = read_table(
        path,
        usecols=[cols[k] for k in keys],
        names=[names.get(cols[k], k.upper()) for k in keys],
        n_fields=n_fields,
    )
    # Per agent: jpscore writes frame by frame, PeTrack exports agent by agent.
    require_increasing_ticks(
        values[:, 1], source=str(path), rows=lines, what="frame", agents=values[:, 0]
    )
    if joined:  # parts hold disjoint frames: a repeat can only be within one part
        require_unique_rows(values[:, 1], values[:, 0], source=str(path), rows=lines)
    z = values[:, 4] * scale if "z" in cols else None
    return values[:, 0], values[:, 1], values[:, 2:4] * scale, z, lines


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


def read_geometry(path: str | os.PathLike[str]) -> Geometry:
    """Walkable area and obstacles of a jpscore geometry XML file (metres).

    Walls (subroom ``polygon`` elements), crossings and transitions are polygonized into
    the walkable area; each ``obstacle``'s polygons into one obstacle polygon. Crossings
    and transitions are also the geometry's ``exits`` (line segments): the doors a
    building drawn from it leaves open.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise LogError(f"{place(path, err.position[0])}: not valid XML ({err})") from None
    except OSError as err:
        raise LogError(
            f"{place(path)}: cannot read the geometry file {path.resolve()} ({err.strerror})"
        ) from None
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
        exits=tuple(transform(d) for d in doors),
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
    warnings.warn(
        f"{place(path)}: the header names the geometry {echo(named.group(1))}, found neither "
        f"as given nor in the trajectory's folder {path.parent.resolve()}; drawn without "
        "walls; " + option_hint("geometry", "PATH"),
        LogWarning,
        stacklevel=4,
    )
    return None


def _warn_glued(path: Path, glued: list[int], head: str) -> None:
    named = _GEOMETRY.search(head)
    read = f"; read the geometry as {echo(named.group(1))}" if named else ""
    warnings.warn(
        f"{place(path, glued[0])}: two header lines glued into one (no line break before "
        f"the second '#'), read as two{read}"
        + (f" ({len(glued)} such lines)" if len(glued) > 1 else ""),
        LogWarning,
        stacklevel=4,
    )


def read(
    path: Path,
    *,
    fps: float | None = None,
    unit: str | None = None,
    parts: str | Sequence[str | os.PathLike[str]] | None = None,
    geometry: str | os.PathLike[str] | None = None,
    columns: str | Sequence[str] | None = None,
) -> Tracks:
    """Read jpscore TXT trajectories (one file or all its parts).

    Parameters
    ----------
    path : pathlib.Path
        The (first) trajectory file.
    fps : float, optional
        Frames per second, overriding the header's ``#framerate`` (required for a file
        without one).
    unit : {'m', 'cm', 'mm'}, optional
        Unit of X, Y and Z, overriding what the header says (metres by default).
    parts : str or list of path-like, optional
        A glob or list of the files to read (relative to the file's folder); by default
        the file and its ``<stem>_<n><suffix>`` siblings.
    geometry : path-like, optional
        The jpscore geometry XML; by default the one the header names, when found.
    columns : str or list of str, optional
        The fields in file order (``'frame,id,x,y'``; other names skip a field),
        instead of the header's names or the default order ``ID FR X Y Z``.

    Returns
    -------
    Tracks
        No actions (all -1, empty vocabulary); ``metadata`` has ``fps``, ``unit``,
        ``parts`` (file names in reading order), ``geometry_file`` (as the header names
        it), ``geometry_read`` (the geometry file read, or None), ``z_range`` ((min, max)
        metres, or None without a Z column) and ``layout`` (``'header'``, ``'columns'``
        or ``'positional'``).
    """
    path = Path(path)
    if unit is not None and unit not in UNITS:
        raise LogError(
            f"{place(path)}: unknown unit {echo(unit)}; expected one of {', '.join(UNITS)}"
        )
    files = _parts(path, parts)
    read_heads = [_head(f) for f in files]
    heads = [h for h, _ in read_heads]
    order = _order(files, heads)
    files, read_heads = [files[i] for i in order], [read_heads[i] for i in order]
    heads = [h for h, _ in read_heads]
    for f, (h, glued) in zip(files, read_heads, strict=True):
        if glued:
            _warn_glued(f, glued, h)
    layouts = [_layout(h, columns, place(f)) for f, h in zip(files, heads, strict=True)]
    rates = [
        _framerate(h, f, fps, named_columns=not layout[3])
        for f, h, layout in zip(files, heads, layouts, strict=True)
    ]
    if len(set(rates)) > 1:
        raise LogError(
            f"{place(files[rates.index(rates[-1])])}: framerate {rates[-1]:g} "
            f"differs from {place(files[0])} ({rates[0]:g}); parts must agree"
        )
    columns_read, last = [], None
    for f, h, layout in zip(files, heads, layouts, strict=True):
        scale = UNITS[unit] if unit else _unit(h)
        ids, frames, xy, z, lines = _read_part(f, h, layout, scale, joined=len(files) > 1)
        if last is not None and frames[0] <= last[0]:
            raise LogError(
                f"{place(f, int(lines[0]))}: part starts at frame {frames[0]:.0f}, "
                f"expected frames after {last[0]:.0f} where {last[1]} ends"
            )
        last = (frames[-1], place(f))
        columns_read.append((ids, frames, xy, z, lines))
    ids, frames, xy, lines = (np.concatenate([c[i] for c in columns_read]) for i in (0, 1, 2, 4))
    z = [c[3] for c in columns_read if c[3] is not None]
    if layouts[0][3]:
        check_id_frame(ids, frames, xy, where=place(path), names="ID FR")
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
    z_all = np.concatenate(z) if z else None
    tracks.metadata.update(
        fps=rates[0],
        unit=unit or _unit_name(heads[0]),
        parts=[f.name for f in files],
        geometry_file=named.group(1) if named else None,
        geometry_read=str(geometry_path) if geometry_path else None,
        z_range=(float(z_all.min()), float(z_all.max())) if z_all is not None else None,
        layout="columns" if columns is not None else "positional" if layouts[0][3] else "header",
    )
    return tracks


def _unit_name(head: str) -> str:
    return {v: k for k, v in UNITS.items()}[_unit(head)]
