"""Recording a motion into a self-contained HTML file that plays it offline (meshcat ``static_html``).

:class:`Recorder` keeps one :class:`~dipmpc.viz.scene.Frame` per animation frame: call :meth:`Recorder.add` every
simulation step and it records only when a frame is due (``fps`` frames per second of simulated time, plus the
instants a push starts and ends, so that a push shorter than a frame still shows). A skipped step costs a
comparison; a recorded one well under a millisecond, as no meshcat server is involved until
:meth:`Recorder.write_html`.

The written file plays the animation once when opened. Opened with ``#t=SECONDS`` after its address
(``file:///tmp/push.html#t=1.25``) it shows the frame at that time since the recording's first frame, paused.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from meshcat.animation import Animation

from ..atomic import write_text_atomic
from ..humanoid import Humanoid
from ..mapping import PendulumState
from .overlay import OverlayState, Push
from .scene import CameraView, Frame, Scene
from .server import MeshcatServer, VisualizationError

DEFAULT_FPS = 30.0
MIN_FPS = 25.0
_VIEWER_LINE = 'var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));'
# meshcat's static page fetches each scene command from a data: URL, asynchronously; a headless browser may then
# take its screenshot before the scene is complete. The recorder runs the commands synchronously instead, in
# order, as the page loads.
_FETCHED_COMMAND = re.compile(
    r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
    r"\.then\(res => res\.arrayBuffer\(\)\)\s*"
    r"\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);"
)
_RUN_COMMAND = """
function dipmpcCommand(base64) {
  var text = atob(base64), bytes = new Uint8Array(text.length);
  for (var i = 0; i < text.length; i++) { bytes[i] = text.charCodeAt(i); }
  try {
    viewer.handle_command_bytearray(bytes);
  } catch (error) {
    console.error("dipmpc: a scene command failed", error);
  }
}
"""
# Right after the last command, in the same script (no frame is drawn in between): "#t=SECONDS" pauses the
# animation at that time; otherwise it plays from the start once the page has loaded.
_PLAYER = """
(function () {
  var animator = viewer.animator;
  if (animator.actions.length === 0) { return; }
  // The animation came first and the static scene after it; three.js's mixer only writes the values it sees
  // change, so restart its actions to let it take the scene as it is now.
  animator.actions.forEach(function (action) { action.stop(); });
  animator.actions.forEach(function (action) { action.play(); });
  var match = /(?:^#|&)t=([0-9.]+)/.exec(window.location.hash);
  if (match) {
    var time = parseFloat(match[1]);
    animator.pause();
    animator.seek(time);
    animator.display_progress(time);
  } else {
    window.addEventListener("load", function () {
      animator.reset();
      animator.play();
    });
  }
})();
"""


class Recorder:
    """Collects a robot's motion with its pendulum overlay at the animation rate.

    Args:
        robot: The humanoid being recorded.
        fps: Animation frames per second of simulated time (at least 25).
        camera: The view of the written file; :meth:`CameraView.for_robot` when omitted.
        title: The HTML page's title.
    """

    def __init__(self, robot: Humanoid, fps: float = DEFAULT_FPS, camera: CameraView | None = None,
                 title: str | None = None):  # fmt: skip
        if not fps >= MIN_FPS:
            raise ValueError(f"fps must be at least {MIN_FPS:g} frames per second of simulated time, got {fps}")
        self.robot = robot
        self.fps = float(fps)
        self.scene = Scene(robot, camera)
        self.title = title or f"dipmpc: {robot.name}"
        self._frames: list[Frame] = []
        self._next_time_s = -math.inf
        self._pushing = False

    @property
    def frames(self) -> tuple[Frame, ...]:
        """The recorded frames, oldest first."""
        return tuple(self._frames)

    @property
    def start_time_s(self) -> float:
        """Simulated time of the first frame: time 0 of the animation."""
        if not self._frames:
            raise VisualizationError("nothing recorded yet: call add() first")
        return self._frames[0].time_s

    def due(self, time_s: float, push_active: bool = False) -> bool:
        """Whether :meth:`add` at ``time_s`` (s) would record a frame: one is due, or a push starts or ends."""
        return time_s >= self._next_time_s - 1e-9 or push_active != self._pushing

    def add(
        self,
        time_s: float,
        q: np.ndarray,
        v: np.ndarray | None = None,
        *,
        cop_m: np.ndarray | None = None,
        push: Push | None = None,
        pendulum: PendulumState | None = None,
        capture_point_m: np.ndarray | None = None,
    ) -> bool:
        """Record the robot at simulated time ``time_s`` (s) if a frame is due; returns whether it did.

        ``q``, ``v``: configuration and velocity (velocity zero if None). ``cop_m``: centre of pressure ``(x, y)``
        (m); not drawn if None. ``push``: the push acting now, None if none. ``pendulum``, ``capture_point_m``:
        pass them if already computed; they are computed from ``q`` and ``v`` otherwise (only for recorded frames).
        """
        if self._frames and time_s <= self._frames[-1].time_s:
            raise ValueError(
                f"time must increase from frame to frame: got {time_s} s after {self._frames[-1].time_s} s"
            )
        push_active = push is not None and bool(np.any(push.force_n != 0.0))
        if not self.due(time_s, push_active):
            return False
        overlay = OverlayState.from_robot(
            self.robot, q, v, cop_m=cop_m, push=push, pendulum=pendulum, capture_point_m=capture_point_m
        )
        self._frames.append(self.scene.frame(time_s, q, overlay))
        self._pushing = push_active
        start = self._frames[0].time_s
        self._next_time_s = start + (math.floor((time_s - start) * self.fps + 1e-6) + 1) / self.fps
        return True

    def animation(self, visualizer) -> Animation:
        """The recorded frames as a meshcat animation of ``visualizer``'s nodes (time 0 at the first frame).

        Positions and orientations of every node are keyed at every frame; scales only for the nodes whose scale
        is not 1 (mirrored meshes, the push arrow), visibility only for the nodes it changes for.
        """
        if not self._frames:
            raise VisualizationError("nothing recorded: call add() before writing the recording")
        start = self._frames[0].time_s
        positions = np.stack([frame.positions_m for frame in self._frames])
        quaternions = np.stack([frame.quaternions for frame in self._frames])
        scales = np.stack([frame.scales for frame in self._frames])
        visible = np.stack([frame.visible for frame in self._frames])
        scaled = np.any(scales != 1.0, axis=(0, 2))
        toggled = np.any(visible != visible[0], axis=0)
        for index in np.flatnonzero(toggled):
            # A hidden node keeps the pose it was last shown at (before it first shows: its first shown pose), so
            # that the interpolation into and out of a hidden frame does not move it while it is still visible.
            shown = np.flatnonzero(visible[:, index])
            source = np.maximum.accumulate(np.where(visible[:, index], np.arange(len(visible)), -1))
            source[source < 0] = shown[0]
            for array in (positions, quaternions, scales):
                array[:, index] = array[source, index]
        animation = Animation(default_framerate=self.fps)
        for k, frame in enumerate(self._frames):
            with animation.at_frame(visualizer, (frame.time_s - start) * self.fps) as keyed:
                for index, path in enumerate(self.scene.node_paths):
                    node = keyed[path]
                    node.set_property("position", "vector3", positions[k, index].tolist())
                    node.set_property("quaternion", "quaternion", quaternions[k, index].tolist())
                    if scaled[index]:
                        node.set_property("scale", "vector3", scales[k, index].tolist())
                    if toggled[index]:
                        node.set_property("visible", "boolean", bool(visible[k, index]))
        return animation

    def write_html(self, path: str | Path) -> Path:
        """Write the recording as one self-contained HTML file (no network access needed to play it)."""
        if not self._frames:
            raise VisualizationError("nothing recorded: call add() before writing the recording")
        first = self._frames[0]
        with MeshcatServer() as server:
            visualizer = server.visualizer
            self.scene.load(visualizer, first.support_polygon_m)
            # The static scene shows the first frame; the animation (if there is more than one) takes it from there.
            self.scene.send(visualizer, first)
            if len(self._frames) > 1:
                visualizer.set_animation(self.animation(visualizer), play=True, repetitions=1)
            html = visualizer.static_html()
        return write_text_atomic(path, with_player(html, self.title))


def with_player(html: str, title: str) -> str:
    """meshcat's static page with its commands run as it loads, the ``#t=SECONDS`` player and a title."""
    html, commands = _FETCHED_COMMAND.subn(r'dipmpcCommand("\1");', html)
    viewer = html.find(_VIEWER_LINE)
    end_of_commands = html.find("</script>", viewer)
    if viewer < 0 or end_of_commands < 0 or commands == 0:
        raise VisualizationError(
            "meshcat's static_html() no longer has the form this recorder extends; use meshcat 0.3.2"
        )
    head = html[:viewer] + _VIEWER_LINE + _RUN_COMMAND
    html = head + html[viewer + len(_VIEWER_LINE) : end_of_commands] + _PLAYER + html[end_of_commands:]
    return html.replace("<title>MeshCat</title>", f"<title>{_escape(title)}</title>", 1)


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
