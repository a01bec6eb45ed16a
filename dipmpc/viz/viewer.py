"""The live viewer: a meshcat server on localhost showing the robot and its pendulum as the motion goes."""

from __future__ import annotations

import numpy as np

from ..humanoid import Humanoid
from ..mapping import PendulumState
from .overlay import OverlayState, Push
from .scene import CameraView, Frame, Scene
from .server import MeshcatServer


class Viewer:
    """A robot with its pendulum overlay in a browser, updated by :meth:`show`.

    Starts its own meshcat server; open :attr:`url` in a browser. Use it as a context manager (or call
    :meth:`close`) so that the server ends with it::

        with Viewer(robot) as viewer:
            print(viewer.url)
            viewer.show(robot.q_standing)

    Args:
        robot: The humanoid to show.
        camera: The initial view; :meth:`CameraView.for_robot` when omitted.
        q: The configuration shown until the first :meth:`show` (the standing posture when omitted).
    """

    def __init__(self, robot: Humanoid, camera: CameraView | None = None, q: np.ndarray | None = None):
        self.robot = robot
        self.scene = Scene(robot, camera)
        self._server = MeshcatServer()
        self._shown: Frame | None = None
        try:
            q = robot.q_standing if q is None else q
            overlay = OverlayState.from_robot(robot, q)
            self.scene.load(self._server.visualizer, overlay.support_polygon_m)
            self._send(self.scene.frame(0.0, q, overlay))
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """The address to open in a browser."""
        return self._server.url

    @property
    def shown(self) -> Frame:
        """The frame on display: every node's pose, as last sent to the browser."""
        return self._shown

    @property
    def visualizer(self):
        """The ``meshcat.Visualizer`` of this viewer, for drawing more (paths under ``visualizer["..."]``)."""
        return self._server.visualizer

    def show(
        self,
        q: np.ndarray,
        v: np.ndarray | None = None,
        *,
        cop_m: np.ndarray | None = None,
        push: Push | None = None,
        pendulum: PendulumState | None = None,
        capture_point_m: np.ndarray | None = None,
    ) -> None:
        """Show the robot at ``q`` (velocity ``v``, zero if None) with its overlay; about 10 ms.

        The arguments are those of :meth:`dipmpc.viz.Recorder.add` (without the time).
        """
        overlay = OverlayState.from_robot(
            self.robot, q, v, cop_m=cop_m, push=push, pendulum=pendulum, capture_point_m=capture_point_m
        )
        self._send(self.scene.frame(0.0, q, overlay))

    def _send(self, frame: Frame) -> None:
        self.scene.send(self._server.visualizer, frame, self._shown)
        self._shown = frame

    def close(self) -> None:
        """End the meshcat server."""
        self._server.close()

    def __enter__(self) -> "Viewer":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
