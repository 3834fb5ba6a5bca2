"""`biomimic view`: the scene holds each body's geoms (once per copy, and once more as the
reference ghost of a policy), and a real headless Chromium loads the page, opens its websocket
and renders a non-blank picture of it."""

import re
import shutil
import socket
import subprocess
import sys
import threading
import time

import imageio.v2 as imageio

from biomimic.analysis.web_viewer import WebViewer, motion_playback, run_playback, visible_geoms
from biomimic.bodies import load_body
from biomimic.runs import shipped_policy

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"  # Debian's package, installed by .ci/run
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
                  "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_scene_holds_every_visible_geom_of_a_motion_a_policy_and_a_pair():
    walk = motion_playback("walk", "legs22")
    legs = len(visible_geoms(load_body("legs22").model))
    assert legs > 20 and walk.num_copies == 1 and walk.act is None
    viewer = WebViewer(walk, port=_free_port())
    try:
        assert viewer.mesh_count == legs and len(viewer.muscle_tendons) > 0
        viewer.show(100)
        assert viewer.frame == 100
    finally:
        viewer.close()
    run = run_playback(shipped_policy("walk-level"), copies=2, seconds=0.2)
    assert run.qpos.shape[1] == 2 and run.ghost.shape == run.qpos.shape and run.act.shape[2] == run.model.na
    viewer = WebViewer(run, port=_free_port())
    try:
        world = sum(int(run.model.geom_bodyid[g]) == 0 for g in visible_geoms(run.model))
        assert viewer.mesh_count == 2 * (2 * legs - world)  # each copy, and its ghost without the world's geoms
    finally:
        viewer.close()
    pair = motion_playback("help_up")
    viewer = WebViewer(pair, port=_free_port())
    try:
        names = {pair.model.body(int(pair.model.geom_bodyid[g])).name.split("/")[0] for g in visible_geoms(pair.model)}
        assert viewer.mesh_count == len(visible_geoms(pair.model)) and len(names) >= 3  # two people and the seat
    finally:
        viewer.close()
    pair_run = run_playback(shipped_policy("help-up"), copies=1, seconds=0.1)  # both agents' policies
    assert pair_run.model.nq == pair.model.nq and pair_run.ghost.shape == pair_run.qpos.shape
    viewer = WebViewer(pair_run, port=_free_port())
    try:
        world = sum(int(pair.model.geom_bodyid[g]) == 0 for g in visible_geoms(pair.model))
        assert viewer.mesh_count == 2 * len(visible_geoms(pair.model)) - world
    finally:
        viewer.close()


def _connections(lines: list[str]) -> int:
    """How many pages opened their websocket: the viewer's own line per client."""
    return sum(bool(re.match(r"client \d+ connected \(", line)) for line in list(lines))


def _screenshot(url: str, shot, profile, budget_ms: int) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--window-size=800,600",
         f"--virtual-time-budget={budget_ms}", f"--screenshot={shot}", url],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip


def test_chromium_loads_the_viewer_and_renders_the_body(tmp_path):
    port = _free_port()
    cli = [sys.executable, "-m", "biomimic.cli", "view", "walk", "--body", "legs22", "--port", str(port),
           "--serve-seconds", "300"]  # fmt: skip
    server = subprocess.Popen(cli, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(server.stdout), daemon=True)
    reader.start()
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not any("serving at" in line for line in lines):
            time.sleep(0.2)
        assert any("serving at" in line for line in lines), "".join(lines)
        assert any(f"1 x {len(visible_geoms(load_body('legs22').model))} meshes" in line for line in lines), lines
        # Chromium's virtual-time budget can run out before the page's scripts have opened the
        # websocket on a busy two-core machine (CI saw it once): a page that never connected is
        # loaded again with a longer budget, and the test asks only that one load connected.
        connected = False
        for attempt, budget_ms in enumerate((15000, 30000, 60000)):
            before = _connections(lines)
            shot = tmp_path / f"view{attempt}.png"
            browser = _screenshot(f"http://localhost:{port}", shot, tmp_path / f"profile{attempt}", budget_ms)
            assert shot.is_file(), browser.stderr[-2000:]
            time.sleep(1.0)  # the server prints the connection from its own thread
            connected = _connections(lines) > before
            if connected:
                break
    finally:
        server.terminate()
        server.wait(timeout=30)
        reader.join(timeout=10)
    assert connected, "".join(lines)  # the page loaded and opened its websocket
    image = imageio.imread(shot)[..., :3].astype(float)
    assert image.shape[:2] == (600, 800)
    # Not blank, and the body in it: white background and grey grid aside, the muscle paths of a
    # motion (no activations: drawn blue) are there, where the camera looks.
    r, b = image[..., 0], image[..., 2]
    blue = (b - r > 80).sum()
    assert image.std() > 10 and blue > 100, (image.std(), blue)
