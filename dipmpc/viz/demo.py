"""A prescribed motion to look at the viewer with: the robot swaying at its ankles after a push-like arrow.

This is kinematics, not a simulation: the whole body turns rigidly about the ankle axis (the line through the
ankle point along y) while the ankle pitch joints turn back, so the feet stay flat where they are (exactly when
the ankle pitch axes lie along y, as TALOS's and G1's do; iCub's are slightly off: at a 3.4° lean its feet move
by 0.1 mm and tilt by 0.3°). The CoP is the linear-inverted-pendulum one that would produce the CoM's motion
under the drawn push, ``p = c - (c_z / g) (c̈ - F / m)``; during the push it lies far ahead of the feet, as no
ankle could hold such a push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..humanoid import Humanoid
from .overlay import Push
from .server import VisualizationError


@dataclass(frozen=True)
class PrescribedMotion:
    """A motion sampled at a fixed rate (SI units; world frame).

    Attributes:
        times_s: n sample times.
        configurations: n x nq robot configurations.
        velocities: n x nv robot velocities.
        cop_m: n x 2 centres of pressure.
        push_point_m: n x 3 pushed points (the upper-body CoM).
        push_force_n: n x 3 push forces, zero while there is no push.
    """

    times_s: np.ndarray
    configurations: np.ndarray
    velocities: np.ndarray
    cop_m: np.ndarray
    push_point_m: np.ndarray
    push_force_n: np.ndarray

    def push(self, index: int) -> Push | None:
        """The push acting at sample ``index``, None if none."""
        if not np.any(self.push_force_n[index]):
            return None
        return Push(self.push_point_m[index], self.push_force_n[index])


def ankle_sway_configuration(robot: Humanoid, lean_rad: float) -> np.ndarray:
    """The standing posture turned forward by ``lean_rad`` (rad) about the ankle axis, the soles kept in place."""
    model, data = robot.model, robot.model.createData()
    q = robot.q_standing.copy()
    pin.computeJointJacobians(model, data, q)
    ankle = robot.ankle_point(q)
    turn = pin.SE3(pin.exp3(np.array([0.0, lean_rad, 0.0])), np.zeros(3))
    about_ankle = pin.SE3(np.eye(3), ankle) * turn * pin.SE3(np.eye(3), -ankle)
    base = about_ankle * pin.XYZQUATToSE3(q[:7])
    q[:7] = pin.SE3ToXYZQUAT(base)
    for joint in robot.ankle_joint_ids:
        axis = pin.getJointJacobian(model, data, joint, pin.WORLD)[3:, model.idx_vs[joint]]
        if model.nvs[joint] != 1 or abs(axis[1]) < 0.99:
            raise VisualizationError(
                f"{robot.name}: the ankle pitch joint {model.names[joint]!r} does not turn about the y axis at "
                "the standing posture, so the ankle sway cannot keep the feet flat"
            )
        q[model.idx_qs[joint]] -= lean_rad / axis[1]
    return q


def ankle_sway(
    robot: Humanoid,
    lean_rad: float = np.radians(4.0),
    duration_s: float = 3.0,
    push_start_s: float = 0.3,
    push_duration_s: float = 0.1,
    rate_hz: float = 200.0,
) -> PrescribedMotion:
    """Standing still until ``push_start_s``, a forward push arrow for ``push_duration_s``, then a damped sway
    forward and back whose largest lean is ``lean_rad`` (rad), sampled at ``rate_hz`` (Hz) for ``duration_s`` (s).

    The arrow's force is a third of the robot's weight, drawn at the upper-body CoM.
    """
    times = np.arange(0.0, duration_s + 0.5 / rate_hz, 1.0 / rate_hz)
    since_push = np.clip(times - push_start_s, 0.0, None)
    profile = np.sin(np.pi * since_push / 1.2) * np.exp(-since_push / 1.5)
    leans = lean_rad * profile / np.abs(profile).max()
    configurations = np.array([ankle_sway_configuration(robot, lean) for lean in leans])
    model, step, count = robot.model, 1.0 / rate_hz, len(times)
    neighbours = [(max(i - 1, 0), min(i + 1, count - 1)) for i in range(count)]
    velocities = np.array([
        pin.difference(model, configurations[before], configurations[after]) / ((after - before) * step)
        for before, after in neighbours
    ])  # fmt: skip
    coms = np.array([robot.com(q) for q in configurations])
    accelerations = np.gradient(np.gradient(coms, step, axis=0), step, axis=0)
    pushing = (times >= push_start_s) & (times < push_start_s + push_duration_s)
    forces = np.zeros((count, 3))
    forces[pushing, 0] = robot.total_mass_kg * robot.pendulum_parameters["sagittal"].gravity_m_s2 / 3.0
    gravity = robot.pendulum_parameters["sagittal"].gravity_m_s2
    cop = coms[:, :2] - (coms[:, 2:3] / gravity) * (accelerations[:, :2] - forces[:, :2] / robot.total_mass_kg)
    push_points = np.array([robot.sub_coms(q)[1] for q in configurations])
    return PrescribedMotion(times, configurations, velocities, cop, push_points, forces)
