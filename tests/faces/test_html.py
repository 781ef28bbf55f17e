"""planner.plot.html: one self-contained 3D page; rendered in headless Chromium.

The page is checked twice: as data (what plotly traces it holds, checked against the route and
the robot layer's own answers) and as a browser sees it (Chromium loads it from a file with no
network, a probe script records console errors, WebGL canvases, the resources fetched and
whether the scrubber moves the robot; a screenshot must show the route's colours in the 3D scene).
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from planner.model.conventions import DEFAULT_ORIENTATION
from planner.plot import html as page
from planner.rules.validation import load_cell

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def cell():
    return load_cell(ROOT / "configs" / "ur5_cell.toml")


@pytest.fixture(scope="module")
def verified(cell):
    from planner.robot.verified_route import plan_verified_route

    w = cell.workspaces
    return plan_verified_route(cell, np.r_[w.centre(1), DEFAULT_ORIENTATION],
                               np.r_[w.centre(3), DEFAULT_ORIENTATION])


@pytest.fixture(scope="module")
def page_text(cell, verified):
    return page.page_html(cell, verified=verified)


def _traces(fig, prefix):
    return [t for t in fig.data if (t.name or "").startswith(prefix)]


# -- the page as data ----------------------------------------------------------------------------
def test_page_is_one_self_contained_document(page_text):
    assert page_text.startswith("<!DOCTYPE html>")
    assert page_text.count("<html") == 1
    # plotly.js is inlined: no script or stylesheet is loaded from anywhere
    assert not re.search(r"<script[^>]+src=", page_text)
    assert not re.search(r"<link[^>]+href=", page_text)
    assert "Plotly.newPlot" in page_text and len(page_text) > 3_000_000


def test_same_input_same_page(cell, verified, page_text):
    assert page.page_html(cell, verified=verified) == page_text


def test_page_names_every_workspace_point_path_and_obstacle(cell, verified):
    fig = page.page_figure(cell, verified=verified)
    names = {t.name for t in fig.data}
    hover = " ".join(str(t.hovertext) for t in fig.data)
    for n in cell.workspaces.numbers:
        assert f"workspace {n}" in hover
    for ob in cell.obstacles:
        assert f"obstacle: {ob.name}" in names
    # obstacles one colour each
    colours = [t.color for t in _traces(fig, "obstacle:")]
    assert len(set(colours)) == len(colours) == len(cell.obstacles)
    assert {"entry points", "exit points", "exit \u2192 entry paths"} <= names
    for link in cell.workspaces.links:
        assert f"path {link.src} \u2192 {link.dst}" in hover


def test_tolerance_half_spheres_stay_inside_their_workspace(cell):
    """Rule 11: the tolerance region is the half of the ball inside the point's workspace."""
    fig = page.page_figure(cell)
    wset = cell.workspaces
    tol = _traces(fig, "entry tolerance") + _traces(fig, "exit tolerance")
    assert len(tol) == 2
    pts = np.concatenate([np.c_[t.x, t.y, t.z] for t in tol])
    # every drawn vertex is inside some workspace and within R of some entry/exit point of it
    owners = wset.contains(pts, eps=0.006)  # the page rounds coordinates to 0.01 mm
    assert owners.any(axis=1).all()
    centres = np.array([wset.to_world(w.number, p.local) for w in wset for p in w.points])
    radii = np.array([w.tolerance for w in wset for p in w.points])
    dist = np.linalg.norm(pts[:, None, :] - centres[None], axis=-1)
    assert (dist <= radii[None] + 0.01).any(axis=1).all()
    # and every point has its half-sphere: a shell of vertices at distance R around it
    assert ((np.abs(dist - radii[None]) < 0.01).sum(axis=0) >= 20).all()


def test_each_move_hover_says_kind_clearance_and_speed(cell, verified):
    fig = page.page_figure(cell, verified=verified)
    moves = [t for t in fig.data if (t.name or "").endswith("move") or "move (detour)" in (t.name or "")]
    assert len(moves) == len(verified.route.moves)
    for k, (t, mv, leg) in enumerate(zip(moves, verified.route.moves, verified.legs)):
        text = t.hovertext[0]
        assert f"move {k + 1}: {mv.kind}" in text
        assert f"clearance {leg.min_clearance_mm:.1f} mm" in text
        assert "speed" in text
        # the line follows the move
        assert np.allclose([t.x[0], t.y[0], t.z[0]], mv.start[:3], atol=0.01)
        assert np.allclose([t.x[-1], t.y[-1], t.z[-1]], mv.end[:3], atol=0.01)


def test_scrubber_moves_the_robot_from_route_start_to_goal(cell, verified):
    """The robot layer's TCP at the first and last pose is where the route starts and ends (an
    independent check of the poses: route geometry vs the robot's own FK)."""
    fig = page.page_figure(cell, verified=verified)
    anim = fig._wspc_animation
    assert anim is not None, "the robot layer has meshes: the page poses them"
    F = len(anim.poses)
    assert 2 <= F <= page.MAX_FRAMES + len(verified.legs) + 1
    slider = fig.layout.sliders[0]
    assert len(slider.steps) == F
    assert np.allclose(anim.tcp[0], verified.route.moves[0].start[:3], atol=0.05)
    assert np.allclose(anim.tcp[-1], verified.route.moves[-1].end[:3], atol=0.05)
    # the slider names the move of each pose, in route order
    order = [int(s.label.split(":")[0]) for s in slider.steps]
    assert order == sorted(order) and order[0] == 1 and order[-1] == len(verified.route.moves)


def test_posed_parts_are_the_robot_layers_placed_meshes(cell, verified):
    """Posing a part with the page's 12 numbers (what its script does) gives the robot layer's
    own placed link meshes (``placed_link_meshes``) at that frame's joints."""
    from planner.robot.kinematics import load_robot
    from planner.robot.meshes import placed_link_meshes

    anim = page.robot_animation(cell, verified)
    robot = load_robot(cell.robot, cell.convention)
    idx, _ = page._frame_indices(verified)
    for f in (0, len(idx) // 2, len(idx) - 1):
        q = verified.joint_path[idx[f]]
        truth = {m.name: m.vertices for m in placed_link_meshes(robot, q)}
        where = {k: i for i, k in enumerate(anim.keys)}
        links = [p for p in anim.parts if not p[0].startswith("tool")]
        assert {p[0] for p in links} == set(truth)
        for name, key, v, _ in links:
            T = anim.poses[f, where[key]]
            posed = v @ T[:9].reshape(3, 3).T + T[9:]
            want = np.unique(np.round(truth[name], 2), axis=0)
            assert posed.shape == want.shape
            assert np.allclose(np.sort(posed, axis=0), np.sort(want, axis=0), atol=0.02)
    # the tool rides on the TCP frame
    assert [p[0] for p in anim.parts if p[1] == -1] == ["tool: spindle"]


def test_bare_xml_page_has_no_robot_and_animates_the_tcp(cell):
    from planner.routing.router import plan_route

    wset = cell.workspaces
    route = plan_route(wset, np.r_[wset.centre(1), DEFAULT_ORIENTATION],
                       np.r_[wset.centre(3), DEFAULT_ORIENTATION])
    fig = page.page_figure(wset, route)
    assert not [t for t in fig.data if "joint frames" in (t.name or "")]
    assert len(fig.frames) == len(route.moves) + 1
    assert "robot checks: not run" in _traces(fig, "inside move")[0].hovertext[0]


# -- the page in a browser -----------------------------------------------------------------------
# Injected first in <head>: records errors (uncaught, console.error, rejected promises) from the
# moment plotly.js loads; after load it moves the scrubber to the last pose and reports.
_PROBE = """<script>
window.__wspc_errors = [];
window.addEventListener('error', e => window.__wspc_errors.push('uncaught: ' + e.message));
window.addEventListener('unhandledrejection', e => window.__wspc_errors.push('rejection: ' + e.reason));
const __err = console.error; console.error = function () {
  window.__wspc_errors.push('console.error: ' + Array.from(arguments).join(' ')); __err.apply(console, arguments); };
window.addEventListener('load', () => {
  const gd = document.getElementById('wspc-plot');
  const out = document.createElement('pre'); out.id = 'wspc-probe'; document.body.appendChild(out);
  const tcp = gd.data.findIndex(t => t.name === 'robot TCP');
  const before = tcp >= 0 ? [gd.data[tcp].x[0], gd.data[tcp].y[0], gd.data[tcp].z[0]] : null;
  const frames = window.wspcPose ? window.wspcFrames
                 : (gd._transitionData && gd._transitionData._frames || []).length;
  const finish = after => { out.textContent = JSON.stringify({
      canvases: Array.from(gd.querySelectorAll('canvas')).map(c => [c.width, c.height]),
      webgl: !!(gd._fullLayout.scene && gd._fullLayout.scene._scene && gd._fullLayout.scene._scene.glplot),
      traces: gd.data.length, frames: frames, before: before, after: after,
      resources: performance.getEntriesByType('resource').map(r => r.name),
      errors: window.__wspc_errors}); };
  if (frames > 1 && tcp >= 0) {
    (window.wspcPose ? window.wspcPose(frames - 1)
     : Plotly.animate(gd, [String(frames - 1)], {mode: 'immediate', frame: {duration: 0, redraw: true},
                      transition: {duration: 0}}))
      .then(() => finish([gd.data[tcp].x[0], gd.data[tcp].y[0], gd.data[tcp].z[0]]),
            e => { window.__wspc_errors.push('animate: ' + e); finish(null); });
  } else finish(null);
});
</script>"""


def _chromium(args, tmp: Path, timeout: float = 180.0) -> subprocess.CompletedProcess:
    profile = tempfile.mkdtemp(dir=tmp, prefix="chromium-profile-")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={profile}", "--use-angle=swiftshader",
           "--enable-unsafe-swiftshader", "--enable-logging=stderr", "--v=0",
           # no network at all: any host name fails to resolve
           "--host-resolver-rules=MAP * ~NOTFOUND", "--window-size=1400,1000",
           "--virtual-time-budget=15000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def needs_chromium():
    """Skip without Chromium, saying so; under CI (``CI`` set, as .ci/run is run) fail instead,
    since .ci/run installs it: CI never skips the browser test."""
    if CHROMIUM is None:
        msg = "chromium is not installed (apt-get install chromium; .ci/run installs it)"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)


def test_page_renders_in_headless_chromium_without_errors(needs_chromium, page_text, verified, tmp_path):
    probed = page_text.replace("<head>", "<head>" + _PROBE, 1)
    f = tmp_path / "view.html"
    f.write_text(probed, encoding="utf-8")
    run = _chromium(["--dump-dom", f.as_uri()], tmp_path)
    m = re.search(r'<pre id="wspc-probe">([^<]*)</pre>', run.stdout)
    assert m, f"the probe did not report; chromium stderr:\n{run.stderr[-3000:]}"
    report = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert report["errors"] == []
    assert not [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln and "Uncaught" in ln]
    assert report["webgl"], "no WebGL scene was made"
    assert any(w > 300 and h > 300 for w, h in report["canvases"])
    assert all(r.startswith(("file:", "data:", "blob:")) for r in report["resources"]), report["resources"]
    # the scrubber's last pose puts the TCP at the goal
    assert np.allclose(report["after"], verified.route.moves[-1].end[:3], atol=0.05)
    assert not np.allclose(report["before"], report["after"], atol=1.0)


def test_screenshot_shows_the_route_in_the_3d_scene(needs_chromium, page_text, tmp_path):
    from matplotlib.image import imread

    f = tmp_path / "view.html"
    f.write_text(page_text, encoding="utf-8")
    shot = tmp_path / "shot.png"
    run = _chromium([f"--screenshot={shot}", f.as_uri()], tmp_path)
    assert shot.exists(), run.stderr[-3000:]
    img = (imread(shot)[..., :3] * 255).round().astype(int)
    # The 3D scene: the plot area left of the legend, above the slider (1400 x 1000 window).
    scene = img[60:600, 150:1150]
    colours = {tuple(c) for c in scene.reshape(-1, 3)[::7]}
    assert len(colours) > 200, "the 3D scene looks blank"

    def near(rgb, tol=40):
        return (np.abs(scene - np.array(rgb)).sum(axis=-1) < tol).sum()

    # the transfer moves (orange) and inside moves (blue) are WebGL lines in the scene
    assert near((0xff, 0x7f, 0x0e)) > 30
    assert near((0x1f, 0x77, 0xb4)) > 30
