"""Looking at a humanoid and its pendulum (``docs/viewer.md``): live in meshcat (:class:`Viewer`), recorded into a
self-contained HTML file (:class:`Recorder`), and plotted over time (:func:`plot_push_log`).

Feeding a push to them, per simulation step::

    recorder = Recorder(robot)                       # and/or: viewer = Viewer(robot); print(viewer.url)
    ...
    recorder.add(t, q, v, cop_m=cop, push=Push(point, force) if pushing else None)
    samples.append(PushSample.from_robot(robot, t, q, cop, force))
    ...
    recorder.write_html("push.html")
    plot_push_log(PushLog.from_samples(samples), "push.png")
"""

from .demo import PrescribedMotion, ankle_sway, ankle_sway_configuration
from .overlay import OVERLAY_COLORS, OverlayState, PendulumPoints, Push, capture_point, pendulum_points
from .plots import PushLog, PushSample, plot_push_comparison, plot_push_log
from .recording import Recorder
from .scene import CameraView, Frame, Scene
from .server import MeshcatServer, VisualizationError
from .viewer import Viewer

__all__ = [
    "OVERLAY_COLORS",
    "CameraView",
    "Frame",
    "MeshcatServer",
    "OverlayState",
    "PendulumPoints",
    "PrescribedMotion",
    "Push",
    "PushLog",
    "PushSample",
    "Recorder",
    "Scene",
    "Viewer",
    "VisualizationError",
    "ankle_sway",
    "ankle_sway_configuration",
    "capture_point",
    "pendulum_points",
    "plot_push_comparison",
    "plot_push_log",
]
