"""dipmpc.viz in a real browser: headless Chromium renders the viewer, and its screenshots are checked pixel by pixel.

The recording is the prescribed ankle sway (:func:`dipmpc.viz.ankle_sway`): TALOS stands, a push arrow acts on it
for 0.1 s, then it leans forward. Chromium takes screenshots of the recorded HTML file opened at ``#t=`` the start,
the middle of the push and the largest lean; another one of the live viewer, in a browser connected to its server.
An element counts as visible when enough pixels of its colour (:data:`dipmpc.viz.OVERLAY_COLORS`, drawn unlit) lie
where the scene's camera projects it; the robot counts as visible when the pixels around its projected body differ
from meshcat's background gradient.

Screenshots go to pytest's temporary folder, and also to ``$DIPMPC_SCREENSHOT_DIR`` when set; their paths are
printed. Without Chromium the tests are skipped (``apt-get install chromium``), except in CI, where they fail.
"""

import asyncio
import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from base64 import b64decode
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot
from PIL import Image

from dipmpc.viz import OVERLAY_COLORS, Recorder, Scene, Viewer, ankle_sway, pendulum_points
from dipmpc.viz.scene import Frame

WIDTH, HEIGHT = 1280, 720
TOLERANCE = 40  # per channel, for colours drawn unlit (antialiased edges aside)
SCREENSHOT_DIR_VARIABLE = "DIPMPC_SCREENSHOT_DIR"
CHROMIUM_FLAGS = (  # headless, offline, no first-run or background work: docs/viewer.md
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    f"--window-size={WIDTH},{HEIGHT}",
)  # fmt: skip


@pytest.fixture(scope="module")
def chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed: .ci/run installs it with `apt-get install -y chromium`")
        pytest.skip("needs the Chromium browser: `apt-get install chromium` (Debian), or put chromium on PATH")
    return path


@dataclass
class Shot:
    """A screenshot of a scene at one of its frames."""

    name: str
    scene: Scene
    frame: Frame
    image: np.ndarray
    path: Path


def keep(request, path: Path, label: str) -> Path:
    """Copy a screenshot to ``$DIPMPC_SCREENSHOT_DIR`` if set, and print where it is."""
    folder = os.environ.get(SCREENSHOT_DIR_VARIABLE)
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        path = Path(shutil.copy(path, Path(folder) / path.name))
    with request.config.pluginmanager.get_plugin("capturemanager").global_and_fixture_disabled():
        print(f"\nscreenshot {label}: {path}")  # printed even when pytest captures the output
    return path


def read_png(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def record_shots(request, chromium: str, recorder: Recorder, frames: dict[str, Frame], folder: Path) -> dict:
    """Screenshots of the recording's HTML file opened at each frame's time."""
    html = recorder.write_html(folder / f"{recorder.robot.name}.html")
    shots = {}
    for name, frame in frames.items():
        time_s = frame.time_s - recorder.start_time_s
        path = folder / f"{recorder.robot.name}_{name}.png"
        with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
            command = [chromium, *CHROMIUM_FLAGS, "--virtual-time-budget=10000", f"--user-data-dir={profile}",
                       f"--screenshot={path}", f"{html.as_uri()}#t={time_s:.6f}"]  # fmt: skip
            result = subprocess.run(command, capture_output=True, text=True, timeout=90)
        assert path.is_file(), f"chromium wrote no screenshot:\n{result.stderr[-3000:]}"
        image = read_png(path)
        assert image.shape == (HEIGHT, WIDTH, 3)
        path = keep(request, path, f"{recorder.robot.name} {name} (t = {time_s:.3f} s)")
        shots[name] = Shot(name, recorder.scene, frame, image, path)
    return shots


@pytest.fixture(scope="module")
def talos(request, chromium, tmp_path_factory) -> dict[str, Shot]:
    robot = cached_robot("talos")
    motion = ankle_sway(robot, lean_rad=math.radians(6.0))
    recorder = Recorder(robot)
    for i, t in enumerate(motion.times_s):
        recorder.add(t, motion.configurations[i], motion.velocities[i], cop_m=motion.cop_m[i], push=motion.push(i))
    scene = recorder.scene
    shaft = scene.node_paths.index(scene.overlay.path("push_shaft"))
    upper = scene.node_paths.index(scene.overlay.path("upper_mass"))
    pushed = [frame for frame in recorder.frames if frame.visible[shaft]]
    frames = {
        "start": recorder.frames[0],
        "push": pushed[len(pushed) // 2],
        "lean": max(recorder.frames, key=lambda frame: frame.positions_m[upper, 0]),
    }
    return record_shots(request, chromium, recorder, frames, tmp_path_factory.mktemp("talos"))


# --- pixels ------------------------------------------------------------------------------------------------------


def colour_mask(image: np.ndarray, element: str) -> np.ndarray:
    value = OVERLAY_COLORS[element]
    rgb = np.array([(value >> 16) & 255, (value >> 8) & 255, value & 255])
    return np.abs(image - rgb).max(axis=2) <= TOLERANCE


def count_near(mask: np.ndarray, pixel: np.ndarray, radius: float) -> int:
    rows, columns = np.ogrid[: mask.shape[0], : mask.shape[1]]
    near = (columns - pixel[0]) ** 2 + (rows - pixel[1]) ** 2 <= radius**2
    return int(np.count_nonzero(mask & near))


def centroid(mask: np.ndarray) -> np.ndarray:
    rows, columns = np.nonzero(mask)
    return np.array([columns.mean(), rows.mean()])


def robot_mask(image: np.ndarray) -> np.ndarray:
    """Pixels that are neither meshcat's background (a vertical gradient, read off the image's left edge, where
    only thin grid lines cross it) nor any overlay colour."""
    background = np.median(image[:, :160], axis=1)[:, None, :]
    differs = np.abs(image - background).max(axis=2) > TOLERANCE
    overlay = np.zeros(differs.shape, dtype=bool)
    for element in OVERLAY_COLORS:
        overlay |= colour_mask(image, element)
    return differs & ~overlay


def project(shot: Shot, points_m: np.ndarray) -> np.ndarray:
    """Pixels (n x 2) where the shot's camera sees world points (n x 3, m)."""
    return shot.scene.camera.project(points_m, shot.image.shape[1], shot.image.shape[0])


def pixel_radius(shot: Shot, centre: np.ndarray, radius_m: float) -> float:
    """Radius (px) of a sphere seen by the shot's camera."""
    camera = shot.scene.camera
    side = np.cross(camera.target_m - camera.position_m, [0.0, 0.0, 1.0])
    a, b = project(shot, np.array([centre, centre + radius_m * side / np.linalg.norm(side)]))
    return float(np.linalg.norm(b - a))


def node_position(shot: Shot, node: str) -> np.ndarray:
    return shot.frame.positions_m[shot.scene.node_paths.index(shot.scene.overlay.path(node))]


def along_rod(shot: Shot, rod: str, fraction: float) -> np.ndarray:
    """The point at ``fraction`` of a rod's length from its bottom end."""
    index = shot.scene.node_paths.index(shot.scene.overlay.path(rod))
    parameters = shot.scene.robot.pendulum_parameters["sagittal"]
    length = parameters.l1_m if rod == "rod1" else parameters.l2_m
    axis = pin.Quaternion(shot.frame.quaternions[index]).toRotationMatrix()[:, 1]
    return shot.frame.positions_m[index] + (fraction - 0.5) * length * axis


def robot_box(shot: Shot) -> tuple[slice, slice]:
    """Image rows and columns around the robot's projected mesh origins and the pendulum's top."""
    count = len(shot.scene.visual_model.geometryObjects)
    top = along_rod(shot, "rod2", 1.0)
    pixels = project(shot, np.vstack([shot.frame.positions_m[:count], top[None, :]]))
    (left, top), (right, bottom) = pixels.min(axis=0), pixels.max(axis=0)
    return slice(int(top), int(bottom)), slice(int(left), int(right))


def assert_masses_drawn(shot: Shot) -> None:
    sizes = shot.scene.overlay.sizes
    for mass, radius in (("lower_mass", sizes.lower_mass_radius_m), ("upper_mass", sizes.upper_mass_radius_m)):
        centre = node_position(shot, mass)
        mask = colour_mask(shot.image, mass)
        radius_px = pixel_radius(shot, centre, radius)
        assert mask.sum() >= 0.7 * math.pi * radius_px**2, f"{shot.name}: {mass} has {mask.sum()} px of its colour"
        offset = np.linalg.norm(centroid(mask) - project(shot, centre)[0])
        assert offset < 0.15 * radius_px, f"{shot.name}: {mass} is drawn {offset:.1f} px from where it should be"


def assert_push_arrow_drawn(shot: Shot) -> None:
    for part in ("push_head", "push_shaft"):
        pixel = project(shot, node_position(shot, part))[0]
        assert count_near(colour_mask(shot.image, "push"), pixel, 10) >= 30, f"{shot.name}: no {part} at {pixel}"


def assert_robot_drawn(shot: Shot) -> None:
    rows, columns = robot_box(shot)
    robot = robot_mask(shot.image)
    assert robot[rows, columns].mean() > 0.25, f"{shot.name}: the robot's meshes are missing"
    assert robot[30:120, :400].mean() < 0.01, f"{shot.name}: the sky should be empty"


# --- the recorded push -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["start", "push", "lean"])
def test_pendulum_overlay_is_drawn_where_the_camera_sees_it(talos, name):
    shot = talos[name]
    assert_masses_drawn(shot)
    for rod, fraction in (("rod1", 0.3), ("rod2", 0.85)):  # away from the masses drawn over them
        pixel = project(shot, along_rod(shot, rod, fraction))[0]
        assert count_near(colour_mask(shot.image, rod), pixel, 6) >= 10, f"{rod} is missing at {pixel}"
    for pivot in ("ankle", "pelvis"):
        pixel = project(shot, node_position(shot, pivot))[0]
        assert count_near(colour_mask(shot.image, "pivots"), pixel, 8) >= 20, f"the {pivot} point is missing"
    for mark, radius in (("cop", 12), ("capture_point", 30)):
        pixel = project(shot, node_position(shot, mark))[0]
        assert count_near(colour_mask(shot.image, mark), pixel, radius) >= 20, f"the {mark} is missing at {pixel}"
    corners = shot.frame.support_polygon_m
    pixels = project(shot, np.column_stack([corners, np.zeros(len(corners))]))
    (left, top), (right, bottom) = pixels.min(axis=0) - 5, pixels.max(axis=0) + 5
    outline = colour_mask(shot.image, "support_polygon")[int(top) : int(bottom), int(left) : int(right)]
    assert outline.sum() >= 100, "the support polygon's outline is missing"


def test_push_arrow_shows_only_while_the_push_acts(talos):
    assert_push_arrow_drawn(talos["push"])
    for name in ("start", "lean"):
        assert colour_mask(talos[name].image, "push").sum() <= 10, f"a push arrow shows at the {name}"


def test_robot_is_drawn_around_its_pendulum(talos):
    for shot in talos.values():
        assert_robot_drawn(shot)


def test_frames_differ_as_the_robot_moves(talos):
    start, push, lean = talos["start"], talos["push"], talos["lean"]
    changed = np.abs(start.image - push.image).max(axis=2) > TOLERANCE
    assert changed.sum() > 500, "the push frame looks like the start"
    # The upper mass moves on screen as the camera projects its motion.
    measured = centroid(colour_mask(lean.image, "upper_mass")) - centroid(colour_mask(start.image, "upper_mass"))
    expected = np.subtract(*(project(shot, node_position(shot, "upper_mass"))[0] for shot in (lean, start)))
    assert np.linalg.norm(expected) > 15.0
    assert np.linalg.norm(measured - expected) < 3.0
    rows, columns = robot_box(start)
    moved = robot_mask(start.image)[rows, columns] != robot_mask(lean.image)[rows, columns]
    assert moved.mean() > 0.02, "the robot's meshes did not move with the lean"


def test_icub_collada_meshes_show(request, chromium, tmp_path):
    """iCub's meshes are Collada files, y-up and partly made of several meshes (legs, arms, chest)."""
    robot = cached_robot("icub")
    recorder = Recorder(robot)
    recorder.add(0.0, robot.q_standing, cop_m=robot.com(robot.q_standing)[:2])
    shot = record_shots(request, chromium, recorder, {"standing": recorder.frames[0]}, tmp_path)["standing"]
    robot_pixels = robot_mask(shot.image)
    points = pendulum_points(robot, robot.pendulum_state(robot.q_standing))
    # The legs: bands 16 cm wide around rod 1, from the shanks to the thighs. With meshcat's own handling of the
    # files, about 4 % of these pixels show the robot; with dipmpc's, about 40 %.
    rod = points.pelvis_m - points.ankle_m
    for low, high in ((0.15, 0.45), (0.55, 0.95)):
        a, b = project(shot, np.array([points.ankle_m + low * rod, points.ankle_m + high * rod]))
        half_width = pixel_radius(shot, points.ankle_m + low * rod, 0.08)
        rows = slice(int(min(a[1], b[1])), int(max(a[1], b[1])))
        columns = slice(int(a[0] - half_width), int(a[0] + half_width))
        assert robot_pixels[rows, columns].mean() > 0.25, f"iCub's legs are missing from {low} to {high} of rod 1"
    head = project(shot, robot.head_point(robot.q_standing))[0]
    assert count_near(robot_pixels, head, 25) > 800, "iCub's head is missing"


# --- the live viewer ---------------------------------------------------------------------------------------------


async def _devtools(url: str, method: str, params: dict) -> dict:
    """Send one Chrome DevTools command to a page and return its result."""
    import tornado.websocket

    connection = await tornado.websocket.websocket_connect(url, max_message_size=1 << 28)
    try:
        await connection.write_message(json.dumps({"id": 1, "method": method, "params": params}))
        while True:
            message = json.loads(await connection.read_message())
            if message.get("id") == 1:
                return message["result"]
    finally:
        connection.close()


def _end_process_group(process: subprocess.Popen) -> None:
    """Terminate a process started with ``start_new_session=True`` and every child it spawned, and reap it."""
    try:
        os.killpg(process.pid, signal.SIGTERM)
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
    except ProcessLookupError:
        process.wait(timeout=30)
    with contextlib.suppress(ProcessLookupError):  # helpers that ignored SIGTERM
        os.killpg(process.pid, signal.SIGKILL)


def _wait_until(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_live_viewer_updates_a_connected_browser(request, chromium, tmp_path):
    robot = cached_robot("talos")
    motion = ankle_sway(robot, lean_rad=math.radians(6.0))
    index = int(np.flatnonzero(np.any(motion.push_force_n != 0.0, axis=1)).mean())  # in the middle of the push
    # Chromium's helper processes outlive its main one and keep writing to the profile for a moment: the browser gets
    # its own process group, ended as a whole, and the profile's removal tolerates a straggler's last file.
    with Viewer(robot) as viewer, tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
        browser = subprocess.Popen(
            [chromium, *CHROMIUM_FLAGS, "--remote-debugging-port=0", f"--user-data-dir={profile}", viewer.url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
        try:
            port_file = Path(profile) / "DevToolsActivePort"
            _wait_until(port_file.is_file, 30, "Chromium's DevTools port")
            targets = urllib.request.urlopen(f"http://127.0.0.1:{port_file.read_text().split()[0]}/json", timeout=10)
            page = next(target["webSocketDebuggerUrl"] for target in json.load(targets) if target["type"] == "page")

            upper_mass = viewer.scene.node_paths.index(viewer.scene.overlay.path("upper_mass"))

            def browser_shows_upper_mass_at_x() -> bool:
                probe = 'viewer.scene_tree.find(["meshcat", "dipmpc", "upper_mass"]).object.position.x'
                shown = asyncio.run(_devtools(page, "Runtime.evaluate", {"expression": probe}))["result"]
                return abs(shown.get("value", math.inf) - viewer.shown.positions_m[upper_mass, 0]) < 1e-6

            _wait_until(browser_shows_upper_mass_at_x, 30, "the scene to load")
            # Connected, the browser follows the robot as it moves.
            viewer.show(motion.configurations[index], motion.velocities[index], cop_m=motion.cop_m[index],
                        push=motion.push(index))  # fmt: skip
            _wait_until(browser_shows_upper_mass_at_x, 30, "the pushed frame")
            png = asyncio.run(_devtools(page, "Page.captureScreenshot", {"format": "png"}))["data"]
        finally:
            _end_process_group(browser)
    path = tmp_path / "talos_live.png"
    path.write_bytes(b64decode(png))
    path = keep(request, path, "talos live, during the push")
    shot = Shot("live", viewer.scene, viewer.shown, read_png(path), path)
    assert_masses_drawn(shot)
    assert_push_arrow_drawn(shot)
    assert_robot_drawn(shot)
