"""``safemotion view``: the 3D view of every run as one HTML file.

Without a browser: the robots' drawings (meshes where the URDF has them, cylinders where
not), the page's data (frames at the requested rate, the checker's ratio per frame, a spike
between two frames kept in the trail colour), the trocar, self-containment and the command
line. With headless Chromium (skipped, with the reason, where it is not installed): the page
loaded from ``file://`` with the network off shows the robot (pixels against the empty
scene and a blank page) in two different postures at two times, with no console error.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import fcntl
import io
import json
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import umsgpack
import yaml
from cli_run import run_cli
from plans import joint_plan, recorded

from safemotion.artifacts import Plan
from safemotion.scenario import Scenario, load_scenario, load_scenario_dict
from safemotion_app.report.view import (
    _window_max,
    build_view_html,
    ratio_colours,
    robot_visuals,
    write_view,
)

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "pick_place_iiwa.yaml"
FPS = 40.0


@dataclasses.dataclass
class Tiny:
    scenario: Scenario
    scenario_path: Path
    plan: Plan  # 0.6 s joint-space move with a large first-joint rotation
    plan_path: Path
    html: Path


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Tiny:
    tmp = tmp_path_factory.mktemp("view")
    data = yaml.safe_load(SCENARIO.read_text())
    data["task"]["sequence"] = [1, 2]
    path = tmp / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    sc = load_scenario(path)
    q1 = sc.waypoint_configuration("1")
    q2 = q1.copy()
    q2[0] += 1.2  # the whole arm swings about the base: a posture visibly different
    q2[3] += 0.4
    plan = recorded(joint_plan(sc.robot, [q1, q2], ["1", "2"], [0.6], dt=0.005), sc, path)
    plan_path = plan.save(tmp / "plan_tiny.npz")
    html = write_view(sc, {"tiny": plan}, tmp / "view.html", fps=FPS)
    return Tiny(sc, path, plan, plan_path, html)


def _page_data(text: str) -> dict[str, Any]:
    m = re.search(r'<script id="sm-data" type="application/json">(.*?)</script>', text, re.S)
    assert m, "the page's data block is missing"
    return json.loads(m.group(1))


def _commands(text: str) -> list[dict[str, Any]]:
    m = re.search(r"const commands = (\[.*?\]);", text, re.S)
    assert m
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(m.group(1))]


# ------------------------------------------------------------------------- no browser


def test_robots_without_meshes_are_cylinders_and_urdf_robots_get_their_meshes() -> None:
    from conftest import robot

    iiwa = robot_visuals(robot("iiwa14"))
    assert iiwa and {v.shape for v in iiwa} == {"cylinder", "sphere"}
    panda = robot_visuals(robot("panda"))  # link0-7 and the hand; fingers: URDF boxes
    assert sum(v.shape == "box" for v in panda) >= 2
    meshes = [v for v in panda if v.shape == "mesh"]
    assert len(meshes) == 9 and all(v.mesh is not None and v.mesh.is_file() for v in meshes)
    assert all(v.mesh.suffix == ".stl" for v in meshes if v.mesh is not None)
    ur5 = robot_visuals(robot("ur5_rcm"))
    assert sum(v.shape == "mesh" for v in ur5) == 7
    # the shaft and wrist the catalogue added are cylinders
    assert any(v.shape == "cylinder" and v.size[0] > 0.35 for v in ur5)
    axis = robot_visuals(robot("iiwa14_linear_axis"))
    assert sum(v.shape == "box" for v in axis) == 2  # carriage and rail


def test_page_is_self_contained_with_one_frame_per_step_and_the_checkers_ratio(
    tiny: Tiny,
) -> None:
    text = tiny.html.read_text()
    assert "MeshCat.Viewer" in text
    # nothing to fetch: no external script, style, image or websocket
    assert not re.search(r"<(script|link|img)[^>]+(src|href)=", text)
    assert "viewer.connect(" not in text
    data = _page_data(text)
    assert data["scenario"] == tiny.scenario.name and data["fps"] == FPS
    (run,) = data["runs"]
    k = int(np.floor(tiny.plan.duration * FPS + 1e-9)) + 1
    assert len(run["pois"][0]["ratio"]) in (k, k + 1)
    assert run["duration"] == pytest.approx(tiny.plan.duration)
    from safemotion.metrics import series

    s = series(tiny.scenario, tiny.plan)
    ratio = [r for r in run["pois"][0]["ratio"] if isinstance(r, float)]
    assert max(ratio) == pytest.approx(np.nanmax(s.pois[0].ratio), rel=0.05)
    cmds = _commands(text)
    kinds = [c["type"] for c in cmds]
    assert kinds.count("set_animation") == 1
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    paths = {a["path"] for a in anim["animations"]}
    assert all(p.startswith("/meshcat/runs/tiny/robot/") for p in paths)
    assert len(paths) == tiny.scenario.robot.n  # every joint's body moves
    trails = [c["path"] for c in cmds if c["type"] == "set_object" and "/trails/" in c["path"]]
    prefix = "/meshcat/runs/tiny/trails/gripper_tip/"
    assert trails[:2] == [prefix + "line", prefix + "points"]
    assert set(trails) <= {prefix + p for p in ("line", "points", "high", "unsafe")}
    # the page's list of trail layers: the extra layers name their frames
    layers = {"/".join(tr["path"]): tr["frames"] for tr in run["trails"]}
    assert layers["meshcat/runs/tiny/trails/gripper_tip/points"] is None
    high = layers.get("meshcat/runs/tiny/trails/gripper_tip/high")
    if high is not None:
        assert high == sorted(high)


def test_a_spike_between_two_frames_colours_its_frame_red() -> None:
    t = np.arange(0, 1.0001, 0.001)
    ratio = np.full_like(t, 0.5)
    ratio[503] = 1.3  # between the frames at 0.500 and 0.525 s
    frames = np.arange(0, 1.0001, 1 / FPS)
    worst = _window_max(t, ratio, frames)
    assert worst.max() == pytest.approx(1.3) and int(np.argmax(worst)) == 20
    assert np.count_nonzero(worst > 1) == 1
    rgb = ratio_colours(np.array([0.0, 1.0, 1.3, np.nan]))
    assert tuple(rgb[2]) == pytest.approx((0.9, 0.05, 0.05))  # red above 1
    assert tuple(rgb[3]) == pytest.approx((1.0, 0.0, 1.0))  # NaN: unverifiable
    assert rgb[0][2] > rgb[0][1] and rgb[1][1] > rgb[1][2]  # viridis: purple ... yellow
    nan = ratio.copy()
    nan[10] = np.nan
    assert np.isnan(_window_max(t, nan, frames)[0])


def test_trocar_scenarios_show_the_trocar_and_each_shaft_line() -> None:
    data = yaml.safe_load((ROOT / "scenarios" / "rcm_ur5.yaml").read_text())
    sc = load_scenario_dict(data, "rcm_ur5.yaml")
    q = sc.q_home.copy()
    q2 = q.copy()
    q2[0] += 0.3
    plan = joint_plan(sc.robot, [q, q2], [sc.sequence[0], sc.sequence[1]], [0.3], dt=0.01)
    text = build_view_html(sc, {"a": plan, "b": plan}, fps=20)
    cmds = _commands(text)
    objects = {c["path"] for c in cmds if c["type"] == "set_object"}
    for run in ("a", "b"):
        assert f"/meshcat/runs/{run}/trocar" in objects
        assert f"/meshcat/runs/{run}/shaft_line/axis" in objects
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert "/meshcat/runs/b/shaft_line" in {a["path"] for a in anim["animations"]}
    data_ = _page_data(text)
    assert data_["trocar"] and data_["runs"][0]["rcm_mm"] is not None
    # side by side: the two robots' labels are apart along y
    (ya, yb) = (label["at"][1] for label in data_["labels"])
    assert yb - ya > 0.5


def test_the_command_writes_a_view_of_a_folder_and_refuses_bad_input(
    tiny: Tiny, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "results"
    folder.mkdir()
    shutil.copy(tiny.plan_path, folder / "plan_ocp.npz")
    code, out, err, _ = run_cli(capsys, "view", str(folder), "--scenario", str(tiny.scenario_path))
    assert code == 0, err
    assert (folder / "view.html").is_file() and "plan:ocp" in out
    # the scenario the artifact records is found without --scenario
    out_file = tmp_path / "x.html"
    code, out, err, _ = run_cli(
        capsys, "view", str(folder / "plan_ocp.npz"), "--out", str(out_file)
    )
    assert code == 0, err
    assert _page_data(out_file.read_text())["runs"][0]["label"] == "plan:ocp"
    code, _, err, _ = run_cli(capsys, "view", str(tmp_path / "missing.npz"))
    assert code == 2 and "no such file" in err
    code, _, err, _ = run_cli(capsys, "view", str(folder), "--only", "nominal")
    assert code == 2 and "plan:ocp" in err
    code, _, err, _ = run_cli(capsys, "view", str(folder), "--fps", "0.1")
    assert code == 2 and "fps" in err
    # an artifact made for another version of the scenario: refused unless --force
    other = tmp_path / "other.yaml"
    data = yaml.safe_load(tiny.scenario_path.read_text())
    data["task"]["nominal_speed"] = 0.1
    other.write_text(yaml.safe_dump(data))
    args = ("view", str(folder), "--scenario", str(other), "--out", str(tmp_path / "y.html"))
    code, _, err, _ = run_cli(capsys, *args)
    assert code == 2 and "--force" in err and not (tmp_path / "y.html").exists()
    code, _, err, _ = run_cli(capsys, *args, "--force")
    assert code == 0, err


# ---------------------------------------------------------------------------- browser
#
# How the browser is driven: the Chrome DevTools protocol over --remote-debugging-pipe (JSON
# messages ending in NUL on file descriptors 3 and 4), about 60 lines and no dependency. It
# waits for the page's own ready flag, puts the network offline before loading, seeks the
# animation and reads every console message and exception as structured events. Chromium's
# `--headless --screenshot` cannot wait for the WebGL frame (it captures at the load event)
# and prints console lines as unstructured stderr; selenium would add a PyPI package and the
# chromedriver process for the same protocol.

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # WebGL in software (SwiftShader), opted in explicitly
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-pipe",
)
WIDTH, HEIGHT = 900, 600


class Browser:
    """Headless Chromium driven over the DevTools pipe."""

    def __init__(self, exe: str) -> None:
        self.profile = tempfile.mkdtemp(prefix="sm-chromium-")
        to_chrome_r, self._w = os.pipe()
        self._r, from_chrome_w = os.pipe()
        fds = (to_chrome_r, from_chrome_w)

        def child() -> None:  # the browser reads commands on fd 3, writes replies on fd 4
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in fds]  # out of 3 and 4's way
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self.profile}", "about:blank"],
            pass_fds=(3, 4),  # kept open after preexec_fn has put the pipes there
            preexec_fn=child,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(to_chrome_r)
        os.close(from_chrome_w)
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []
        try:
            target = self.send("Target.createTarget", url="about:blank")["targetId"]
            self.session = self.send("Target.attachToTarget", targetId=target, flatten=True)[
                "sessionId"
            ]
        except BaseException:
            self.close()  # no browser left behind
            raise

    def _message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._r], [], [], left)[0]:
                raise TimeoutError("chromium did not answer")
            chunk = os.read(self._r, 1 << 20)
            if not chunk:
                raise EOFError("chromium closed the pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def send(self, method: str, timeout: float = 20.0, **params: Any) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params}
        if hasattr(self, "session"):
            msg["sessionId"] = self.session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return dict(reply.get("result", {}))
            self.events.append(reply)

    def evaluate(self, expression: str) -> Any:
        r = self.send("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def open(self, url: str, ready: str = "!!(window.safemotionView || {}).ready") -> None:
        """Load ``url`` and wait until it is loaded and ``ready`` (JS) holds."""
        self.send("Page.navigate", url=url)
        deadline = time.monotonic() + 15.0
        while not self.evaluate(f"document.readyState === 'complete' && ({ready})"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"{url} did not become ready")
            time.sleep(0.1)

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        # two animation frames, so that the scene at the new time has been drawn
        self.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        png = base64.b64decode(self.send("Page.captureScreenshot", format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)

    def errors(self) -> list[str]:
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(str(p.get("exceptionDetails")))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(str(p.get("args")))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(str(p["entry"].get("text")))
        return out

    def requests(self) -> list[str]:
        return [
            e["params"]["request"]["url"]
            for e in self.events
            if e.get("method") == "Network.requestWillBeSent"
        ]

    def close(self) -> None:
        with contextlib.suppress(TimeoutError, EOFError, RuntimeError, OSError):
            self.send("Browser.close", timeout=5)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for fd in (self._r, self._w):
            with contextlib.suppress(OSError):
                os.close(fd)
        shutil.rmtree(self.profile, ignore_errors=True)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    if CHROMIUM is None:
        pytest.skip(
            "headless Chromium not installed (Debian: apt-get install chromium; .ci/run "
            "installs it): the browser test of view.html is skipped"
        )
    b = Browser(CHROMIUM)
    try:
        for domain in ("Runtime", "Log", "Page", "Network"):
            b.send(f"{domain}.enable")
        b.send(
            "Network.emulateNetworkConditions",
            offline=True,
            latency=0,
            downloadThroughput=-1,
            uploadThroughput=-1,
        )
        b.send(
            "Emulation.setDeviceMetricsOverride",
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )
        yield b
    finally:
        b.close()


HIDE_OVERLAY = (
    "document.getElementById('sm-panel').style.display = 'none';"
    "for (const e of document.querySelectorAll('.sm-label')) e.style.visibility = 'hidden';"
    "true"
)


def test_the_page_shows_the_robot_moving_offline_without_console_errors(
    tiny: Tiny, browser: Browser
) -> None:
    url = tiny.html.resolve().as_uri()
    browser.open("about:blank", ready="true")
    blank = browser.screenshot()
    shots = {}
    for t in (0.05, 0.55):
        browser.open(f"{url}?t={t}")
        assert browser.evaluate("viewer.animator.time") == pytest.approx(t)
        assert f"t = {t:.3f}" in browser.evaluate("document.getElementById('sm-panel').innerText")
        browser.evaluate(HIDE_OVERLAY)
        shots[t] = browser.screenshot()
    # the empty scene: the same page with the run hidden (background, grid, axes only)
    browser.evaluate(
        "viewer.scene_tree.find(['meshcat', 'runs']).set_property('visible', false);"
        "viewer.set_dirty(); true"
    )
    empty = browser.screenshot()
    a, b = shots[0.05], shots[0.55]
    assert a.shape == (HEIGHT, WIDTH, 3)
    # not blank: far more structure than a blank page, and the robot's pixels are there
    assert a.std() > blank.std() + 10
    robot_a = np.abs(a - empty).sum(axis=2) > 60
    robot_b = np.abs(b - empty).sum(axis=2) > 60
    assert robot_a.mean() > 0.005 and robot_b.mean() > 0.005, (robot_a.mean(), robot_b.mean())
    # two postures: in the robot's region the two times differ
    region = robot_a | robot_b
    moved = (np.abs(a - b).sum(axis=2) > 60) & region
    assert moved.sum() > 0.3 * min(robot_a.sum(), robot_b.sum())
    assert browser.errors() == []
    outside = [u for u in browser.requests() if not u.startswith(("file:", "data:", "about:"))]
    assert outside == []


def test_compare_writes_view_html_next_to_the_report_and_links_it(
    tiny: Tiny, tmp_path: Path
) -> None:
    from safemotion_app.compare import Comparison, Run
    from safemotion_app.report.artifacts import save_artifacts
    from safemotion_app.report.comparison import write_report

    comp = Comparison(tiny.scenario)
    comp.runs["ocp+qp"] = Run.judge(tiny.scenario, "ocp+qp", tiny.plan)
    save_artifacts(comp, tmp_path)
    paths = write_report(comp, tmp_path, [])
    assert (tmp_path / "view.html").is_file() and not comp.failures
    assert "[view.html](view.html)" in paths["md"].read_text()
    assert _page_data((tmp_path / "view.html").read_text())["runs"][0]["label"] == "ocp+qp"
    # a view that cannot be made is a failure of the comparison, not a lost run
    broken = Comparison(tiny.scenario)
    good = comp.runs["ocp+qp"]
    bad = dataclasses.replace(good.series, q=good.series.q[:, :2])  # not this robot's joints
    broken.runs["x"] = Run("x", tiny.plan, bad, good.metrics)
    out = tmp_path / "broken"
    out.mkdir()
    save_artifacts(broken, out)
    assert (out / "x.npz").is_file()
    assert not (out / "view.html").exists() and broken.failures
    assert "[view.html]" not in write_report(broken, out, [])["md"].read_text()
