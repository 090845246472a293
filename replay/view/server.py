"""The viewer's web server: the page, the log as arrays, explain, and 3D frames.

Standard library only (``http.server``), bound to 127.0.0.1 by default. Routes:

* ``/`` and ``/static/NAME``: the page and its assets, from a fixed table of names
  (never a path joined from the request: nothing else on disk can be reached);
* ``/api/scene``: JSON of the run (times, agent ids, geometry, exits, areas, bounds),
  its walkable area and exits those of :mod:`replay.simlog.exits` (the exits are the
  openings the 3D frame's walls are opened at);
* ``/api/rows``: the log's rows as one binary buffer (layout in :func:`rows_buffer`), so
  the browser draws the plan for any time without asking again;
* ``/api/explain?agent=ID&t=T``: :func:`replay.explain.explain` as JSON;
* ``/api/timeline.png?agent=ID&t=T``: :func:`replay.explain.plot_timeline`;
* ``/api/frame.png?t=T[&overlay=a,b]``: the 3D frame, rendered by one worker thread
  that owns the GL context.

A request the server cannot answer gets a 4xx (a ReplayError's message in a 400, 404
for anything unknown), an internal failure a 500 with one line: never a traceback.
"""

from __future__ import annotations

import json
import math
import queue
import sys
import threading
from dataclasses import replace
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import TYPE_CHECKING
from urllib.parse import parse_qs, urlsplit

import numpy as np

from replay.errors import ReplayError

if TYPE_CHECKING:  # imported where used: the viewer starts without the heavy stages
    from replay.animation.schedule import Animation
    from replay.scene import Scene
    from replay.simlog import Tracks
    from replay.simlog.exits import Openings

STATIC = {  # URL path -> (file in replay/view/static, content type)
    "/": ("index.html", "text/html; charset=utf-8"),
    "/static/viewer.js": ("viewer.js", "text/javascript; charset=utf-8"),
    "/static/viewer.css": ("viewer.css", "text/css; charset=utf-8"),
}


class BadRequest(Exception):
    """A request with a missing or malformed parameter (answered 400)."""


def rows_buffer(tracks: Tracks) -> bytes:
    """The log's rows for the page, little-endian: ``tick_starts`` int32 (T + 1), then
    ``agent`` int32 (N, indices into the agent ids), ``xy`` float32 (N, 2) metres,
    ``action`` int16 (N, -1 none) padded to 4 bytes."""
    r = tracks.rows
    parts = [
        np.asarray(tracks.tick_starts, "<i4"),
        np.asarray(r.agent, "<i4"),
        np.asarray(r.xy, "<f4"),
        np.asarray(r.action, "<i2"),
    ]
    data = b"".join(p.tobytes() for p in parts)
    return data + b"\0" * (-len(data) % 4)


class Session:
    """One scene being viewed: read once, animated and rendered on demand."""

    def __init__(self, scene: Scene):
        from replay.scene import load_tracks

        self.scene = scene
        self.tracks = load_tracks(scene)
        self._anim: Animation | None = None
        self._openings: Openings | None = None
        self._lock = threading.Lock()
        self._jobs: queue.Queue = queue.Queue()
        self._worker: threading.Thread | None = None

    @property
    def openings(self) -> Openings:
        """The scene's openings, as the renderer resolves them (replay.scene)."""
        with self._lock:
            if self._openings is None:
                from replay.scene import scene_openings

                self._openings = scene_openings(self.scene, self.tracks)
            return self._openings

    @property
    def animation(self) -> Animation:
        """The scene's animation, the same as the renderer's (replay.scene)."""
        opened = self.openings
        with self._lock:
            if self._anim is None:
                from replay.scene import scene_animation

                _, _, self._anim = scene_animation(self.scene, tracks=self.tracks, opened=opened)
            return self._anim

    def summary(self) -> dict:
        from replay.simlog.exits import walkable as walkable_area

        tracks, scene = self.tracks, self.scene
        geo = tracks.geometry
        xy = tracks.rows.xy
        walkable = walkable_area(geo, xy)
        return {
            "name": str(scene.source),
            "times": [round(float(t), 6) for t in tracks.times],
            "fps": scene.animation.fps,
            "agent_ids": [_plain(i) for i in tracks.agent_ids],
            "n_rows": int(tracks.n_rows),
            "vocabulary": list(tracks.vocabulary),
            "walkable": _rings(walkable),
            "obstacles": [_rings(o) for o in (geo.obstacles if geo is not None else ())],
            "exits": [e.round(3).tolist() for e in self.openings.areas()],
            "areas": [
                {"name": n, "polygon": np.asarray(p, float).round(3).tolist()}
                for n, p in scene.overlay.plane_areas_m
            ],
            "bounds": [float(v) for v in (*xy.min(axis=0), *xy.max(axis=0))],
            "trail_s": scene.overlay.trail_s,
        }

    def explain(self, agent: int, t: float) -> dict:
        from replay.explain import as_text, explain

        report = explain(self.animation, agent, t, thresholds=self.scene.thresholds)
        return {**report, "text": as_text(report)}

    def timeline_png(self, agent: int, t: float) -> bytes:
        import tempfile
        from pathlib import Path

        from replay.explain import agent_timeline, plot_timeline

        timeline = agent_timeline(self.animation, agent, thresholds=self.scene.thresholds)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "timeline.png"
            plot_timeline(timeline, t, path)
            return path.read_bytes()

    def frame_png(self, t: float, overlays: tuple) -> bytes:
        """The 3D frame at ``t`` with ``overlays``, rendered by the worker thread."""
        self.animation.frame_index(t)  # a bad time is the caller's error, here
        reply: queue.Queue = queue.Queue()
        with self._lock:
            if self._worker is None:
                self._worker = threading.Thread(target=self._render_loop, daemon=True)
                self._worker.start()
        self._jobs.put((t, overlays, reply))
        ok, value = reply.get()
        if not ok:
            raise value
        return value

    def _render_loop(self) -> None:
        import io

        from PIL import Image

        from replay.pipeline import SceneRenderer

        renderer = None
        while (job := self._jobs.get()) is not None:
            t, overlays, reply = job
            try:
                if renderer is None:  # the GL context lives and dies in this thread
                    renderer = SceneRenderer(self.scene, tracks=self.tracks)
                renderer.overlay = replace(self.scene.overlay, show=overlays)
                image = renderer.frame(renderer.frame_index(t))
                out = io.BytesIO()
                Image.fromarray(image).save(out, format="PNG")
                reply.put((True, out.getvalue()))
            except BaseException as err:  # handed to the request thread, which answers
                reply.put((False, err))  # it: nothing may leave a request waiting forever
        if renderer is not None:
            renderer.close()

    def close(self) -> None:
        if self._worker is not None:
            self._jobs.put(None)
            self._worker.join(timeout=10)


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def _rings(geometry) -> list:
    """Exterior and interior rings of a shapely (Multi)Polygon as lists of [x, y]."""
    if geometry is None:
        return []
    polygons = getattr(geometry, "geoms", [geometry])
    rings = []
    for p in polygons:
        if p.geom_type != "Polygon":
            continue
        rings.append(np.asarray(p.exterior.coords).round(3).tolist())
        rings += [np.asarray(r.coords).round(3).tolist() for r in p.interiors]
    return rings


def _number(query: dict, key: str) -> float:
    try:
        value = float(query[key][0])
    except (KeyError, IndexError, ValueError) as err:
        raise BadRequest(f"expected a number {key}=..., got {query.get(key)}") from err
    if not math.isfinite(value):
        raise BadRequest(f"expected a finite number {key}=..., got {value}")
    return value


def _agent(query: dict):
    value = _number(query, "agent")
    if not value.is_integer():
        raise BadRequest(f"expected an agent id agent=..., got {value}")
    return int(value)


def _overlays(query: dict) -> tuple:
    from replay.render.overlay import OVERLAYS

    names = tuple(n for n in query.get("overlay", [""])[0].split(",") if n)
    unknown = [n for n in names if n not in OVERLAYS]
    if unknown:
        raise BadRequest(f"unknown overlay {', '.join(unknown)}; known: {', '.join(OVERLAYS)}")
    return names


class Handler(BaseHTTPRequestHandler):
    """Answers the routes of the module docstring; ``server.session`` is the Session."""

    server_version = "replay-view"
    server: ViewServer  # the server that made this handler

    def do_GET(self) -> None:
        try:
            url = urlsplit(self.path)
            query = parse_qs(url.query)
            self._route(url.path, query)
        except BadRequest as err:
            self._send_json({"error": str(err)}, HTTPStatus.BAD_REQUEST)
        except ReplayError as err:
            self._send_json({"error": f"{type(err).__name__}: {err}"}, HTTPStatus.BAD_REQUEST)
        except BrokenPipeError:
            pass
        except Exception as err:  # one line, never a traceback; the console says what
            sys.stderr.write(
                f"replay view: internal error on {self.path}: {type(err).__name__}: {err}\n"
            )
            self._send_json(
                {"error": f"internal error: {type(err).__name__}"},
                HTTPStatus.INTERNAL_SERVER_ERROR,
            )

    def do_POST(self) -> None:
        self._send_json({"error": "only GET is served"}, HTTPStatus.METHOD_NOT_ALLOWED)

    do_PUT = do_DELETE = do_PATCH = do_POST

    def _route(self, path: str, query: dict) -> None:
        session = self.server.session
        if path in STATIC:
            name, kind = STATIC[path]
            body = resources.files("replay.view").joinpath("static", name).read_bytes()
            return self._send(body, kind)
        if path == "/api/scene":
            return self._send_json(session.summary())
        if path == "/api/rows":
            return self._send(rows_buffer(session.tracks), "application/octet-stream")
        if path == "/api/explain":
            return self._send_json(session.explain(_agent(query), _number(query, "t")))
        if path == "/api/timeline.png":
            png = session.timeline_png(_agent(query), _number(query, "t"))
            return self._send(png, "image/png")
        if path == "/api/frame.png":
            png = session.frame_png(_number(query, "t"), _overlays(query))
            return self._send(png, "image/png")
        self._send_json({"error": f"not found: {path}"}, HTTPStatus.NOT_FOUND)

    def _send_json(self, value, status=HTTPStatus.OK) -> None:
        self._send(json.dumps(value).encode(), "application/json", status)

    def _send(self, body: bytes, kind: str, status=HTTPStatus.OK) -> None:
        self.send_response(status)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format, *args) -> None:  # quiet: the terminal is the user's
        pass


class ViewServer(ThreadingHTTPServer):
    """The HTTP server of one :class:`Session` (its handlers find it as ``server.session``)."""

    daemon_threads = True

    def __init__(self, address: tuple[str, int], session: Session):
        self.session = session
        super().__init__(address, Handler)


def make_server(session: Session, *, host: str = "127.0.0.1", port: int = 0) -> ViewServer:
    """A server for ``session`` on ``host``:``port`` (0: a free port); ``serve_forever``
    it, ``shutdown`` and ``server_close`` it after."""
    return ViewServer((host, port), session)
