"""Plots of a push experiment over time: CoM and CoP against the support bounds, leans, k1, k2 and the push.

A controller fills a :class:`PushLog` (one row per control tick, or :meth:`PushLog.from_samples` from one
:class:`PushSample` per tick) and :func:`plot_push_log` draws it into a PNG: one column per plane (sagittal x,
frontal y), one row per quantity, the push interval shaded in every panel.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Sequence

import numpy as np

from ..atomic import write_atomic
from ..humanoid import PLANES, Humanoid
from ..mapping import PendulumState

_PLANE_AXES = {"sagittal": "x", "frontal": "y"}


@dataclass(frozen=True)
class PushSample:
    """One tick of a push experiment (SI units, world frame; the plane pairs are ``(sagittal, frontal)``).

    Attributes:
        time_s: Simulated time.
        com_m: CoM ``(x, y)``.
        cop_m: Centre of pressure ``(x, y)``.
        support_x_m, support_y_m: ``(min, max)`` of the support polygon along x and along y.
        theta1_rad, theta2_rad: Leans of rod 1 and rod 2 in both planes.
        k1, k2: Normalised mass positions ``d / l`` in both planes.
        push_force_n: Push force ``(x, y, z)``; zero when there is no push.
    """

    time_s: float
    com_m: tuple[float, float]
    cop_m: tuple[float, float]
    support_x_m: tuple[float, float]
    support_y_m: tuple[float, float]
    theta1_rad: tuple[float, float]
    theta2_rad: tuple[float, float]
    k1: tuple[float, float]
    k2: tuple[float, float]
    push_force_n: tuple[float, float, float]

    @classmethod
    def from_robot(
        cls,
        robot: Humanoid,
        time_s: float,
        q: np.ndarray,
        cop_m: np.ndarray,
        push_force_n: np.ndarray | None = None,
        pendulum: PendulumState | None = None,
    ) -> "PushSample":
        """The sample of ``robot`` at configuration ``q`` (its pendulum state computed unless given)."""
        state = robot.pendulum_state(q) if pendulum is None else pendulum
        polygon = robot.support_polygon(q)
        planes = [state.plane(plane) for plane in PLANES]
        force = np.zeros(3) if push_force_n is None else np.asarray(push_force_n, dtype=float)
        return cls(
            time_s=float(time_s),
            com_m=(float(state.com_m[0]), float(state.com_m[1])),
            cop_m=(float(cop_m[0]), float(cop_m[1])),
            support_x_m=(float(polygon[:, 0].min()), float(polygon[:, 0].max())),
            support_y_m=(float(polygon[:, 1].min()), float(polygon[:, 1].max())),
            theta1_rad=tuple(p.theta1_rad for p in planes),
            theta2_rad=tuple(p.theta2_rad for p in planes),
            k1=tuple(p.k1 for p in planes),
            k2=tuple(p.k2 for p in planes),
            push_force_n=(float(force[0]), float(force[1]), float(force[2])),
        )


@dataclass(frozen=True)
class PushLog:
    """The time series of a push experiment: n ticks, SI units, world frame; plane columns are (sagittal, frontal).

    Attributes:
        time_s: n times (s), increasing.
        com_m: n x 2 CoM ``(x, y)`` (m).
        cop_m: n x 2 centre of pressure ``(x, y)`` (m).
        support_x_m: n x 2 ``(min, max)`` of the support polygon along x (m).
        support_y_m: n x 2 ``(min, max)`` of the support polygon along y (m).
        theta1_rad: n x 2 leans of rod 1 (rad).
        theta2_rad: n x 2 leans of rod 2 (rad).
        k1: n x 2 normalised lower-mass positions ``d1 / l1``.
        k2: n x 2 normalised upper-mass positions ``d2 / l2``.
        push_force_n: n x 3 push force (N), zero when there is no push.
        title: Shown above the plots (robot, controller, push).
    """

    time_s: np.ndarray
    com_m: np.ndarray
    cop_m: np.ndarray
    support_x_m: np.ndarray
    support_y_m: np.ndarray
    theta1_rad: np.ndarray
    theta2_rad: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    push_force_n: np.ndarray
    title: str = ""

    def __post_init__(self) -> None:
        time = np.asarray(self.time_s, dtype=float)
        if time.ndim != 1 or time.size < 2 or np.any(np.diff(time) <= 0.0):
            raise ValueError("PushLog.time_s must hold at least two increasing times (s)")
        object.__setattr__(self, "time_s", time)
        for field in fields(self):
            if field.name in ("time_s", "title"):
                continue
            value = np.asarray(getattr(self, field.name), dtype=float)
            columns = 3 if field.name == "push_force_n" else 2
            if value.shape != (time.size, columns):
                raise ValueError(
                    f"PushLog.{field.name} must have shape ({time.size}, {columns}) to match time_s, got {value.shape}"
                )
            object.__setattr__(self, field.name, value)

    @classmethod
    def from_samples(cls, samples: Sequence[PushSample], title: str = "") -> "PushLog":
        """Stack one sample per tick into a log."""
        columns = {field.name: np.array([getattr(s, field.name) for s in samples]) for field in fields(PushSample)}
        return cls(**columns, title=title)


def plot_push_log(log: PushLog, path: str | Path) -> Path:
    """Draw ``log`` into a PNG at ``path`` (written atomically) and return the path.

    Rows: CoM and CoP with the support bounds (m), leans θ1 and θ2 (deg), k1 and k2, push force (N); columns:
    sagittal (x) and frontal (y) plane.
    """
    # A bare Figure renders with Agg and leaves pyplot's global state (and the user's backend) alone.
    from matplotlib.figure import Figure

    time = log.time_s
    pushing = np.linalg.norm(log.push_force_n, axis=1) > 0.0
    figure = Figure(figsize=(12, 10), constrained_layout=True)
    axes = figure.subplots(4, 2, sharex=True)
    for column, plane in enumerate(PLANES):
        axis = _PLANE_AXES[plane]
        support = log.support_x_m if axis == "x" else log.support_y_m
        top = axes[0, column]
        top.fill_between(time, support[:, 0], support[:, 1], color="0.85", label="support polygon")
        top.plot(time, log.com_m[:, column], color="k", label=f"CoM {axis}")
        top.plot(time, log.cop_m[:, column], color="tab:red", label=f"CoP {axis}")
        top.set_ylabel(f"{axis} (m)")
        top.set_title(f"{plane} plane")
        leans = axes[1, column]
        leans.plot(time, np.degrees(log.theta1_rad[:, column]), color="tab:green", label="θ1 (rod 1)")
        leans.plot(time, np.degrees(log.theta2_rad[:, column]), color="tab:olive", label="θ2 (rod 2)")
        leans.set_ylabel("lean (deg)")
        masses = axes[2, column]
        masses.plot(time, log.k1[:, column], color="tab:purple", label="k1 = d1 / l1")
        masses.plot(time, log.k2[:, column], color="tab:cyan", label="k2 = d2 / l2")
        masses.set_ylabel("k")
        push = axes[3, column]
        push.plot(time, log.push_force_n[:, column], color="tab:pink", label=f"push F{axis}")
        push.set_ylabel("force (N)")
        push.set_xlabel("time (s)")
        for panel in axes[:, column]:
            _shade(panel, time, pushing)
            panel.grid(True, alpha=0.3)
            panel.legend(loc="upper right", fontsize="small")
    if log.title:
        figure.suptitle(log.title)
    return write_atomic(path, lambda temporary: figure.savefig(temporary, format="png", dpi=100))


def plot_push_comparison(
    logs: Sequence[PushLog], labels: Sequence[str], plane: str, path: str | Path, title: str = ""
) -> Path:
    """Draw the same push under several controllers side by side into a PNG at ``path`` (written atomically).

    One column per log (headed by its label), in the push's ``plane`` (``"sagittal"`` or ``"frontal"``); rows: CoM
    and CoP with the support bounds (m), leans θ1 and θ2 and the hip angle θ2 - θ1 (deg), k1 and k2. The rows share
    their y axes, so that the columns compare at a glance; a log that ends early ended at a fall or a step.
    ``title`` goes above the columns.
    """
    from matplotlib.figure import Figure

    if len(logs) != len(labels) or not logs:
        raise ValueError(f"give one label per log: {len(logs)} logs, {len(labels)} labels")
    if plane not in PLANES:
        raise ValueError(f"unknown plane {plane!r}: use one of {', '.join(PLANES)}")
    column = PLANES.index(plane)
    axis = _PLANE_AXES[plane]
    figure = Figure(figsize=(5.5 * len(logs), 8), constrained_layout=True)
    axes = figure.subplots(3, len(logs), sharex=True, sharey="row", squeeze=False)
    for index, (log, label) in enumerate(zip(logs, labels)):
        time = log.time_s
        pushing = np.linalg.norm(log.push_force_n, axis=1) > 0.0
        support = log.support_x_m if axis == "x" else log.support_y_m
        top, leans, masses = axes[:, index]
        top.fill_between(time, support[:, 0], support[:, 1], color="0.85", label="support polygon")
        top.plot(time, log.com_m[:, column], color="k", label=f"CoM {axis}")
        top.plot(time, log.cop_m[:, column], color="tab:red", label=f"CoP {axis}")
        top.set_title(label)
        theta1, theta2 = np.degrees(log.theta1_rad[:, column]), np.degrees(log.theta2_rad[:, column])
        leans.plot(time, theta1, color="tab:green", label="θ1 (rod 1)")
        leans.plot(time, theta2, color="tab:olive", label="θ2 (rod 2)")
        leans.plot(time, theta2 - theta1, color="tab:brown", ls="--", label="hip angle θ2 - θ1")
        masses.plot(time, log.k1[:, column], color="tab:purple", label="k1 = d1 / l1")
        masses.plot(time, log.k2[:, column], color="tab:cyan", label="k2 = d2 / l2")
        masses.set_xlabel("time (s)")
        for panel in axes[:, index]:
            _shade(panel, time, pushing)
            panel.grid(True, alpha=0.3)
            panel.legend(loc="upper right", fontsize="small")
    axes[0, 0].set_ylabel(f"{axis} (m)")
    axes[1, 0].set_ylabel("angle (deg)")
    axes[2, 0].set_ylabel("k")
    figure.suptitle(f"{title}: {plane} plane" if title else f"{plane} plane")
    return write_atomic(path, lambda temporary: figure.savefig(temporary, format="png", dpi=100))


def _shade(panel, time: np.ndarray, pushing: np.ndarray) -> None:
    """Shade the intervals where the push acts."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], pushing.astype(int), [0]])))
    for start, end in zip(edges[::2], edges[1::2]):
        panel.axvspan(time[start], time[min(end, time.size - 1)], color="tab:pink", alpha=0.15, lw=0)
