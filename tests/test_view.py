"""replay view: the server's routes (what it serves and refuses) over real HTTP, and the
page in a real browser: Debian's headless Chromium driven by Playwright."""

import http.client
import json
import os
import shutil
import threading
from dataclasses import replace

import numpy as np
import pytest
import shapely
from conftest import ROOT

from replay.render.snapshot import check, read_png
from replay.scene import load_scene
from replay.view.server import Session, make_server

EXAMPLE = ROOT / "scenes" / "examples" / "continuous.rlog"
GOLDEN = ROOT / "tests" / "golden"
CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="module")
def server():
    scene = load_scene(EXAMPLE)
    # The scene's one exit (the walls open there, and the plan draws it).
    exit_ = shapely.Polygon([(10.0, 2.0), (11.0, 2.0), (11.0, 4.0), (10.0, 4.0)])
    scene = replace(
        scene,
        building=replace(scene.building, openings_from="none", openings=(exit_,)),
        render=replace(scene.render, width_px=480, height_px=270, antialias=1),
    )
    session = Session(scene)
    srv = make_server(session, port=0)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield srv
    srv.shutdown()
    srv.server_close()
    session.close()


def get(server, path: str, method: str = "GET"):
    """(status, content type, body) of a raw request: the path is sent as written."""
    host, port = server.server_address[:2]
    con = http.client.HTTPConnection(host, port, timeout=120)
    con.putrequest(method, path, skip_accept_encoding=True)
    con.endheaders()
    reply = con.getresponse()
    body = reply.read()
    con.close()
    return reply.status, reply.getheader("Content-Type"), body


@pytest.mark.parametrize(
    "path",
    [
        "/static/../../pyproject.toml",
        "/static/%2e%2e/%2e%2e/pyproject.toml",
        "/static/..%2f..%2fpyproject.toml",
        "/../../../../etc/passwd",
        "//etc/passwd",
        "/static/viewer.js/../../server.py",
        "/static/",
        "/static/index.html",
        "/replay/view/server.py",
        "/scenes/examples/continuous.rlog",
    ],
)
def test_nothing_but_the_page_and_its_data_is_served(server, path):
    status, kind, body = get(server, path)
    assert status == 404 and kind == "application/json"
    assert b"[build-system]" not in body and b"root:" not in body and b"import" not in body
    assert json.loads(body)["error"].startswith("not found")


@pytest.mark.parametrize(
    ("path", "message"),
    [
        ("/api/explain?agent=abc&t=1", "expected a number agent=..."),
        ("/api/explain?agent=3", "expected a number t=..."),
        ("/api/explain?agent=3.5&t=1", "expected an agent id"),
        ("/api/explain?agent=999&t=1", "no agent with id 999"),
        ("/api/explain?agent=3&t=nan", "expected a finite number t=..."),
        ("/api/explain?agent=3&t=1e9", "outside the log"),
        ("/api/frame.png?t=1e9", "outside the log"),
        ("/api/frame.png?t=1&overlay=bogus", "unknown overlay bogus"),
        ("/api/timeline.png?agent=999&t=1", "no agent with id 999"),
    ],
)
def test_bad_requests_get_a_400_and_one_line(server, path, message):
    status, kind, body = get(server, path)
    assert status == 400 and kind == "application/json"
    error = json.loads(body)["error"]
    assert message in error and "\n" not in error and "Traceback" not in error


def test_other_methods_are_refused(server):
    for method in ("POST", "PUT", "DELETE"):
        status, _, body = get(server, "/api/scene", method)
        assert status == 405 and b"only GET" in body


@pytest.mark.gl  # the frame route renders (the server's GL worker)
@pytest.mark.slow
def test_the_data_routes(server):
    status, _, body = get(server, "/api/scene")
    scene = json.loads(body)
    assert status == 200 and scene["agent_ids"] == [1, 2, 3, 4, 5]
    assert len(scene["exits"]) == 1 and scene["walkable"]
    status, kind, rows = get(server, "/api/rows")
    t, n = len(scene["times"]), scene["n_rows"]
    assert (
        kind == "application/octet-stream"
        and len(rows) == (4 * (t + 1 + 3 * n) + 2 * n + 3) // 4 * 4
    )
    starts = np.frombuffer(rows, "<i4", t + 1)
    assert starts[0] == 0 and starts[-1] == n
    status, kind, png = get(server, "/api/frame.png?t=6&overlay=time,ids")
    assert status == 200 and kind == "image/png" and png[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------ in a browser
def browser_context(tmp_path):
    """Debian's chromium under Playwright with a fresh profile; fail in CI, skip
    elsewhere, when either is missing (the Makefile installs chromium)."""
    problem = None
    if not shutil.which(CHROMIUM):
        problem = f"{CHROMIUM} not found (apt-get install chromium; make sysdeps does)"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        problem = "playwright is not installed (the test extra has it)"
    if problem:
        if os.environ.get("CI"):
            pytest.fail(problem)
        pytest.skip(problem)
    return sync_playwright(), str(tmp_path / "profile")


@pytest.mark.gl  # the page asks for a 3D frame
@pytest.mark.slow  # a browser drives the page: seconds
def test_the_page_steps_explains_and_renders_in_a_browser(server, tmp_path):
    manager, profile = browser_context(tmp_path)
    host, port = server.server_address[:2]
    with manager as p:
        context = p.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            headless=True,
            args=FLAGS,
            viewport={"width": 1280, "height": 900},
        )
        try:
            page = context.new_page()
            page.goto(f"http://{host}:{port}/")
            page.wait_for_function("window.replayView.ready", timeout=60_000)
            assert page.inner_text("#status") == "ready"
            # Step with the keyboard and the buttons.
            page.focus("#plan")
            for _ in range(3):
                page.keyboard.press("ArrowRight")
            assert page.evaluate("window.replayView.frame()") == 3
            assert "frame 3" in page.inner_text("#time")
            page.click("#back")
            assert page.evaluate("window.replayView.frame()") == 2
            page.keyboard.press("Space")  # play ...
            page.wait_for_function("window.replayView.frame() > 6", timeout=20_000)
            page.keyboard.press("Space")  # ... and pause
            stopped = page.evaluate("window.replayView.frame()")
            page.wait_for_timeout(300)
            assert page.evaluate("window.replayView.frame()") == stopped
            # Jump to t = 6 s, then compare the plan with its golden image.
            page.fill("#jump", "6")
            page.dispatch_event("#jump", "change")
            assert page.evaluate("window.replayView.frame()") == 180
            shot = tmp_path / "plan.png"
            page.locator("#plan").screenshot(path=str(shot))
            verdict = check(
                read_png(shot),
                GOLDEN / "view_plan.png",
                update=bool(os.environ.get("REPLAY_UPDATE_GOLDEN")),
                tolerance=0.01,  # text rasterised by the browser's fonts
            )
            assert verdict.ok, verdict.message
            # Click agent 3: it is highlighted, its explain panel and timeline appear.
            x, y = page.evaluate("window.replayView.screenOf(3)")
            page.locator("#plan").click(position={"x": x, "y": y})
            page.wait_for_function(
                "document.getElementById('panel').textContent.startsWith('agent 3 at')",
                timeout=60_000,
            )
            panel = page.inner_text("#panel")
            assert "agent 3 at t = 6 s" in panel and "animator:" in panel
            page.wait_for_function(
                "document.getElementById('timeline').naturalWidth > 0", timeout=60_000
            )
            # The 3D frame of this time, with overlays, rendered by replay.
            page.click("#render3d")
            page.wait_for_function(
                "document.getElementById('frame').naturalWidth > 0", timeout=120_000
            )
            assert page.evaluate("document.getElementById('frame').naturalWidth") == 480
            page.screenshot(path=os.environ.get("REPLAY_VIEW_SCREENSHOT", tmp_path / "page.png"))
        finally:
            context.close()
