"""``replay view``: a local web page for stepping through a run.

replay view SCENE [--host 127.0.0.1] [--port 0] [--no-browser]
"""

from __future__ import annotations

import sys
from pathlib import Path

from replay.cli.animation import CATALOG_HELP, SCENE_HELP, load_scene_args, one_line_warnings
from replay.cli.reading import add_reader_options


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "view",
        help="step through a run in a local web page",
        description="Serve a page for stepping through a run: a plan drawn in the browser "
        "from the log (geometry, exits, every agent, ids, trails, density) that scrubs "
        "instantly; play/pause, one frame back and on (left/right arrows, space plays), "
        "jump to a time, playback speed; click an agent for its explain panel and "
        "timeline; the 3D frame of the current time rendered on demand, with overlays. "
        "Only the page's own assets and data made from the scene are served.",
    )
    p.add_argument("scene", type=Path, metavar="SCENE", help=SCENE_HELP)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=0, help="port (default 0: a free one)")
    p.add_argument("--no-browser", action="store_true", help="do not open a browser")
    p.add_argument("--catalog", metavar="CATALOG", help=CATALOG_HELP)
    add_reader_options(p)
    p.set_defaults(func=_view)


def _view(args) -> int:
    import webbrowser

    from replay.errors import SceneError
    from replay.view.server import Session, make_server

    if not 0 <= args.port <= 65535:
        raise SceneError(f"--port: expected 0..65535, got {args.port}")
    scene = load_scene_args(args)
    with one_line_warnings():
        session = Session(scene)
    try:
        server = make_server(session, host=args.host, port=args.port)
    except OSError as err:
        raise SceneError(f"--host {args.host} --port {args.port}: cannot listen ({err})") from err
    url = f"http://{args.host}:{server.server_port}/"
    print(f"replay view: {url} (Ctrl-C stops)", flush=True)
    if not args.no_browser:
        webbrowser.open(url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("replay view: stopped", file=sys.stderr)
    finally:
        server.server_close()
        session.close()
    return 0
