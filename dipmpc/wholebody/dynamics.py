r"""Whole-body inverse dynamics: one QP per tick in the accelerations and the contact forces, for torque control.

The variables are the generalised accelerations :math:`\dot v` (nv) and the ground's force at each corner of both
soles, :math:`f` (24, N, world axes; :class:`~dipmpc.wholebody.contacts.SoleContacts`). With :math:`G` the map of
corner forces to generalised forces and :math:`f_e` the generalised force of an estimated external force,

.. math::

    \min_{\dot v, f}\; \tfrac12 \sum_i w_i \lVert A_i [\dot v; f] - b_i \rVert^2

    \text{s.t.}\quad M_b \dot v + h_b = G_b f + f_{e,b}, \qquad J_s \dot v + \dot J_s v = -K_d J_s v + K_p e_s,

    \qquad C_\mu f \le 0, \qquad \textstyle\sum_{\text{sole}} f_z \ge f_{\min}, \qquad
    |M_a \dot v + h_a - G_a f - f_{e,a}| \le \tau_{\max}, \qquad \dot v_{\min} \le \dot v_j \le \dot v_{\max}

- hard: the six floating-base rows of the equations of motion (the torques then follow from the actuated rows),
  both soles held (their accelerations, with a damping of their velocity and a pull back onto their reference
  placement), each corner's friction pyramid, each sole's least load, the joints' torque limits, and the joints'
  position and velocity limits as acceleration bounds (a joint may brake to its limit within
  ``joint_limit_horizon_s``);
- soft (:class:`DynamicsWeights`): the lower and upper CoMs' accelerations, or the whole CoM's; the trunk's angular
  acceleration; the centroidal angular momentum's rate; the joints' accelerations towards a posture; the forces
  towards an even share of the weight.

The CoM's and the angular momentum's rows are written in the forces alone, by Newton and Euler for the whole body
(:math:`m \ddot c = \sum f + m g + F_e`, :math:`\dot L = \sum (p_k - c) \times f_k + (p_e - c) \times F_e`), which is
exact and needs no Jacobian. The upper CoM's row is its Jacobian's, and the lower CoM's is the whole body's less it.

Each tick, :meth:`InverseDynamics.update` computes what the QP needs at the measured state in one pass (mass matrix,
bias, Jacobians and their drifts, the sub-CoMs and the momentum, exposed as :class:`DynamicsState` for the
controller's feedback laws); :meth:`InverseDynamics.solve` fills the QP in one compiled call and solves it with
ProxQP's dense backend, warm-started from the previous tick's solution::

    dynamics = InverseDynamics(robot)
    state = dynamics.update(q, v)
    result = dynamics.solve(DynamicsTargets(com_acceleration=kp * (c_ref - state.com) - kd * state.com_velocity))
    result.tau_Nm, result.status
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import proxsuite

from ..humanoid import Humanoid
from ..mapping import PendulumState
from . import kernels
from .contacts import SoleContacts
from .ik import MAX_INNER_ITERATIONS, trunk_frame_id

GRAVITY_M_S2 = 9.81
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Acceleration bounds from the joint limits never exceed this (rad/s², m/s²): beyond it the bound is no bound.
_MAX_JOINT_ACCELERATION = 1e4
CLOSED_FORM_ATTEMPTS = 6
"""Active sets a tick may try before leaving its QP to ProxQP (see :func:`dipmpc.wholebody.kernels.active_set_qp`)."""
# A held variable's or active row's multiplier this far on the wrong side (cost units) still counts as pushing.
_MULTIPLIER_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DynamicsWeights:
    r"""Weights of the soft tasks, in the cost :math:`\tfrac12 \sum w \lVert \text{error} \rVert^2`.

    The ranks: the sub-CoMs' accelerations first (the balance), then the angular momentum (the hip's work), the trunk,
    the posture, and the forces' regularisation last. A CoM acceleration error of 1 m/s² moves the centre of pressure
    by about as much as an angular momentum rate error of ``m z`` N m (TALOS: 80 N m), hence the two weights' ratio.

    Attributes:
        com: The whole CoM's acceleration task, per (m/s²)², sideways and vertically.
        com_x_factor: Along the world's x axis (the robot's forward at standing) the whole CoM's task weighs this many
            times ``com``. Forward and backward, stopping the CoM comes before the pendulum's shape and the trunk:
            five times (with the soles' 2 mm CoP margin) raised the push benchmark's sagittal J_max under ``full`` by
            1 to 4 N s on TALOS, G1, iCub and ARMAR-4; sideways the same weight made the unloaded foot slide sooner.
        relative: The task of the upper CoM's acceleration relative to the lower one's (the pendulum's shape: its hip
            and masses), per (m/s²)²; the sub-CoMs' targets are given to the QP as the whole CoM's and this.
        trunk: The trunk's angular acceleration task, per (rad/s²)².
        momentum: The centroidal angular momentum rate task, per (N m)².
        posture: Every joint's acceleration towards the posture task's, per (rad/s²)².
        force: The pull of each corner force's share along each pyramid edge towards an even share of the weight,
            per N² (it spreads the forces and keeps them off the pyramid's faces).
        arms_tied: The posture weight of the arm joints when the arms are tied (per (rad/s²)²).
    """

    com: float = 2e3
    com_x_factor: float = 5.0
    relative: float = 5e2
    trunk: float = 10.0
    momentum: float = 0.0
    posture: float = 1.0
    force: float = 1e-5
    arms_tied: float = 1e3

    def __post_init__(self):
        for name in ("com", "com_x_factor", "relative", "trunk", "momentum", "posture", "force", "arms_tied"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"DynamicsWeights.{name} must be a finite number >= 0, got {value!r}")


class DynamicsStatus(str, enum.Enum):
    """How a tick of :class:`InverseDynamics` ended."""

    SOLVED = "solved"
    """The QP was solved: the torques realise the tasks at best within every constraint."""
    RELAXED = "relaxed"
    """The QP was infeasible with the joint limits (a joint at its limit needing more torque than it has to stop): it
    was solved again without the joints' position limits, which the torque limits still bound."""
    FAILED = "failed"
    """No solution: the torques are not to be used (the controller holds a safe command)."""


@dataclass
class DynamicsState:
    """What the QP needs at the measured state, computed once per tick by :meth:`InverseDynamics.update`.

    Positions in the world frame (m), velocities in m/s, rad/s. The controller reads the CoMs, their velocities and the
    momentum for its feedback laws; the rest is the QP's.

    Attributes:
        q, v: The measured configuration and velocity.
        com, com_velocity: The whole body's CoM and its velocity.
        lower_com, upper_com, lower_com_velocity, upper_com_velocity: The sub-CoMs and their velocities.
        angular_momentum: The centroidal angular momentum (3, N m s, world axes, about the CoM).
        ankle_point: The mid-point of the two ankle joints (the pendulum's pivot).
        trunk_rotation, trunk_angular_velocity: The trunk link's orientation (3 x 3) and angular velocity (world axes).
        sole_rotations, sole_positions: The soles' orientations (2 x 3 x 3) and origins (2 x 3).
    """

    nv: int
    q: np.ndarray = None
    v: np.ndarray = None
    mass_matrix: np.ndarray = None
    bias: np.ndarray = None
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lower_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    upper_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    lower_com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    upper_com_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    upper_jacobian: np.ndarray = None
    upper_drift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_momentum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ankle_point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    trunk_rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    trunk_angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    trunk_jacobian: np.ndarray = None  # 6 x nv, world-aligned at the trunk frame
    trunk_angular_drift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sole_jacobians: np.ndarray = None  # 12 x nv, world-aligned at each sole frame
    sole_drifts: np.ndarray = field(default_factory=lambda: np.zeros(12))
    sole_velocities: np.ndarray = field(default_factory=lambda: np.zeros(12))
    sole_errors: np.ndarray = field(default_factory=lambda: np.zeros(12))
    sole_rotations: np.ndarray = field(default_factory=lambda: np.zeros((2, 3, 3)))
    sole_positions: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    corner_arms: np.ndarray = field(default_factory=lambda: np.zeros((8, 3)))  # corners from their sole's origin
    corner_positions: np.ndarray = field(default_factory=lambda: np.zeros((8, 3)))
    contact: np.ndarray = None  # nv x 24: generalised force of unit corner forces

    def __post_init__(self):
        nv = self.nv
        self.mass_matrix = np.zeros((nv, nv))
        self.bias = np.zeros(nv)
        self.upper_jacobian = np.zeros((3, nv))
        self.trunk_jacobian = np.zeros((6, nv))
        self.sole_jacobians = np.zeros((12, nv))
        self.contact = np.zeros((nv, 24))


@dataclass(frozen=True)
class DynamicsTargets:
    """What one tick of :class:`InverseDynamics` is asked for (world frame, SI units; ``None``: no such task).

    Attributes:
        com_acceleration: The whole CoM's acceleration (3, m/s²).
        relative_acceleration: The upper CoM's acceleration relative to the lower one's (3, m/s²): the rate of the
            pendulum's shape (its hip and mass positions).
        trunk_rotation: The trunk's target orientation (3 x 3); the reference of :meth:`InverseDynamics.reset` when
            ``None``. ``trunk_angular_velocity`` (3, rad/s) is its feed-forward rate.
        momentum_rate: The centroidal angular momentum's rate (3, N m); ``None``: the task damps the momentum.
        posture_q, posture_v: Joint positions (nv - 6) and velocities the posture task pulls towards (the standing
            posture at rest by default).
        external_force_n, external_point_m: An external force known to act now (3, N) and the point it acts at (3, m),
            e.g. from :class:`~dipmpc.wholebody.observer.ExternalWrenchObserver`.
    """

    com_acceleration: np.ndarray | None = None
    relative_acceleration: np.ndarray | None = None
    trunk_rotation: np.ndarray | None = None
    trunk_angular_velocity: np.ndarray | None = None
    momentum_rate: np.ndarray | None = None
    posture_q: np.ndarray | None = None
    posture_v: np.ndarray | None = None
    external_force_n: np.ndarray | None = None
    external_point_m: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class DynamicsResult:
    """One tick's answer of :class:`InverseDynamics`.

    Attributes:
        tau_Nm: Joint torques (nv - 6, Pinocchio's order of ``v[6:]``), N m or N.
        accelerations: Generalised accelerations (nv) the torques give with the contact forces, if the model is right.
        corner_forces_n: The ground's force at each sole corner (2 x 4 x 3, N, world axes; left sole first).
        sole_wrenches: Each sole's wrench at its frame's origin, world axes (2 x 6: N, then N m).
        contact_momentum_rate: The rate of the centroidal momentum the contact forces give (6,: their sum, N, and
            their moment about the CoM, N m), which :class:`~dipmpc.wholebody.ExternalWrenchObserver` compares with
            the measured one.
        status: See :class:`DynamicsStatus`.
        iterations: ProxQP's iterations.
        solve_time_us: Wall time of :meth:`InverseDynamics.solve` (µs).
    """

    tau_Nm: np.ndarray
    accelerations: np.ndarray
    corner_forces_n: np.ndarray
    sole_wrenches: np.ndarray
    contact_momentum_rate: np.ndarray
    status: DynamicsStatus
    iterations: int
    solve_time_us: float

    @property
    def left_share(self) -> float:
        """The share of the vertical load on the left sole."""
        left, right = self.sole_wrenches[0, 2], self.sole_wrenches[1, 2]
        return float(left / (left + right)) if left + right > 0.0 else 0.5


class InverseDynamics:
    """The torque-level whole-body QP of a humanoid standing on both feet (see the module docstring).

    Args:
        robot: The humanoid.
        contacts: The soles' contact model; :meth:`SoleContacts.for_robot` by default (μ = 0.7).
        weights: Weights of the soft tasks (a :class:`DynamicsWeights`, or a dict of its fields).
        arms_tied: Hold the arm joints at their standing angles relative to the trunk (the paper's "arms tied").
        tick_s: The control period (s): the joints' velocity limits become acceleration bounds over it.
        sole_gains: ``(stiffness 1/s², damping 1/s)`` of the soles' hold: their accelerations pull them back onto
            their reference placements and damp their velocity.
        trunk_gains, posture_gains, momentum_damping_1_s: The trunk's and the joints' PD laws towards their targets
            (1/s², 1/s), and the rate (1/s) at which the momentum task damps the momentum when given no rate.
        joint_limit_horizon_s: A joint's acceleration is bounded so that it can stop at its position limit, and come
            back within its velocity limit, within this time (s).
        trunk_link: The link whose orientation the trunk task holds (see :class:`~dipmpc.wholebody.WholeBodyIK`).
        eps_abs: ProxQP's absolute accuracy (in the units of the rows: N, m/s²).
        max_iterations: ProxQP's limit of outer (augmented-Lagrangian) iterations per attempt; each one's inner
            iterations are capped at :data:`~dipmpc.wholebody.ik.MAX_INNER_ITERATIONS`. A tick makes up to three
            attempts (warm, cold, joint limits relaxed).
    """

    def __init__(
        self,
        robot: Humanoid,
        contacts: SoleContacts | None = None,
        weights: DynamicsWeights | dict | None = None,
        arms_tied: bool = False,
        tick_s: float = 1e-3,
        sole_gains: tuple[float, float] = (100.0, 20.0),
        trunk_gains: tuple[float, float] = (100.0, 20.0),
        posture_gains: tuple[float, float] = (25.0, 10.0),
        momentum_damping_1_s: float = 10.0,
        joint_limit_horizon_s: float = 0.1,
        trunk_link: str | None = None,
        eps_abs: float = 1e-6,
        max_iterations: int = 30,
    ):
        if not (math.isfinite(tick_s) and tick_s > 0.0):
            raise ValueError(f"tick_s must be a positive duration in seconds, got {tick_s!r}")
        if not (math.isfinite(joint_limit_horizon_s) and joint_limit_horizon_s > 0.0):
            raise ValueError(f"joint_limit_horizon_s must be a positive duration in seconds, got {joint_limit_horizon_s!r}")
        for name, gains in (("sole_gains", sole_gains), ("trunk_gains", trunk_gains), ("posture_gains", posture_gains)):
            if len(gains) != 2 or not all(math.isfinite(g) and g >= 0.0 for g in gains):
                raise ValueError(f"{name} must be (stiffness 1/s², damping 1/s), both >= 0, got {gains!r}")
        self.robot = robot
        self.contacts = SoleContacts.for_robot(robot) if contacts is None else contacts
        if isinstance(weights, dict):
            weights = DynamicsWeights(**weights)
        self.weights = DynamicsWeights() if weights is None else weights
        self.arms_tied = bool(arms_tied)
        self.tick_s = float(tick_s)
        self.sole_gains, self.trunk_gains, self.posture_gains = sole_gains, trunk_gains, posture_gains
        self.momentum_damping_1_s = float(momentum_damping_1_s)
        self.joint_limit_horizon_s = float(joint_limit_horizon_s)
        model = robot.model
        self._model, self._data = model, model.createData()
        nv = self._nv = model.nv
        self.trunk_frame_id = trunk_frame_id(robot, trunk_link)
        if any(model.nqs[j] != 1 for j in range(2, model.njoints)):
            raise ValueError(f"{robot.name}: the inverse dynamics supports one-dof joints only below the floating base")
        self.state = DynamicsState(nv)
        self._masses = np.array([robot.total_mass_kg, robot.lower_mass_kg, robot.upper_mass_kg])
        self._gravity = np.array([0.0, 0.0, -GRAVITY_M_S2])
        self._torque_limits = model.effortLimit[6:].copy()
        self._torque_limits[~(np.isfinite(self._torque_limits) & (self._torque_limits > 0.0))] = 1e20
        self._lower_limits, self._upper_limits = model.lowerPositionLimit[7:].copy(), model.upperPositionLimit[7:].copy()
        velocity = model.velocityLimit[6:].copy()
        self._velocity_limits = np.where(np.isfinite(velocity) & (velocity > 0.0), velocity, np.inf)
        # Which joints move the trunk and each sole, for their Jacobians from the joints' (kernels.frame_jacobian).
        self._supports = np.zeros((3, nv), dtype=bool)
        for row, frame_id in enumerate((self.trunk_frame_id, *robot.sole_frame_ids)):
            for joint in model.supports[model.frames[frame_id].parentJoint]:
                if joint > 0:
                    start = model.joints[joint].idx_v
                    self._supports[row, start : start + model.joints[joint].nv] = True
        self._zero_v = np.zeros(nv)
        self._no_force = np.zeros(3)
        self._posture_weights = np.full(nv - 6, self.weights.posture)
        if self.arms_tied:
            self._posture_weights[robot.arm_v_indices - 6] = self.weights.arms_tied
        self._com_weights = self.weights.com * np.array([self.weights.com_x_factor, 1.0, 1.0])
        self._no_com_weights = np.zeros(3)
        self._trunk_weights = np.full(3, self.weights.trunk)
        self._momentum_weights = np.full(3, self.weights.momentum)
        # The QP's size: the joints' accelerations and the corners' generator weights; the right sole's and the
        # base's rows; the joint torques' (the soles' least loads are the corners' floors, no rows).
        self._n = (nv - 6) + 8 * self.contacts.generators.shape[1]
        self._n_in = nv - 6
        self._generator_reference = np.full(8 * self.contacts.generators.shape[1],
                                            robot.total_mass_kg * GRAVITY_M_S2 / (8 * self.contacts.generators.shape[1]))
        no = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
        self._no_active_set = (no[0], no[1], no[0], no[1])
        self._active_set = self._no_active_set
        self.closed_form = True
        self._zero_joints = np.zeros(nv - 6)
        self._sole_gains = np.array(sole_gains, dtype=float)
        self._trunk_gains = np.array(trunk_gains, dtype=float)
        self._posture_gains = np.array(posture_gains, dtype=float)
        self._frame_ids = (self.trunk_frame_id, *robot.sole_frame_ids)
        self._placements = np.zeros((3, 4, 4))
        self._ankles = np.zeros((2, 3))
        self._views = self._views_of(self._data)
        self._eps_abs, self._max_iterations = float(eps_abs), int(max_iterations)
        self.reset()

    def _views_of(self, data: pin.Data) -> tuple:
        """What :meth:`update` reads from ``data`` after its passes, as arrays that view it: the whole and upper
        CoMs, the ankle joints' origins, the whole and upper CoMs' velocities, the upper CoM's acceleration, the
        waist joint's rotation and the joints' stacked Jacobian. Each of Pinocchio's Python accessors costs about
        0.6 µs; the views stay valid for ``data``'s lifetime, since its vectors never reallocate."""
        waist, (left, right) = self.robot.waist_joint_id, self.robot.ankle_joint_ids
        return (data.com[0], data.com[waist], data.oMi[left].translation, data.oMi[right].translation, data.vcom[0],
                data.vcom[waist], data.acom[waist], data.oMi[waist].rotation, data.J)  # fmt: skip

    def __getstate__(self) -> dict:
        # The views point into this object's Pinocchio data and would not follow a copy of it.
        return {key: value for key, value in self.__dict__.items() if key != "_views"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views = self._views_of(self._data)

    # --- references ----------------------------------------------------------------------------------------------

    def reset(self, q: np.ndarray | None = None) -> None:
        """Take the soles' and the trunk's reference placements, and the default posture, from ``q`` (the standing
        posture by default), and start a new solver workspace."""
        q = self.robot.q_standing if q is None else np.asarray(q, dtype=float)
        model, data = self._model, self._data
        pin.framesForwardKinematics(model, data, q)
        self.sole_references = tuple(data.oMf[f].copy() for f in self.robot.sole_frame_ids)
        self._sole_references = np.array([reference.homogeneous for reference in self.sole_references])
        self.trunk_rotation_reference = data.oMf[self.trunk_frame_id].rotation.copy()
        self.posture_reference = q[7:].copy()
        self._new_workspace()

    def _new_workspace(self) -> None:
        self._qp = proxsuite.proxqp.dense.QP(self._n, 12, self._n_in, True)
        self._active_set = self._no_active_set
        settings = self._qp.settings
        settings.eps_abs = self._eps_abs
        settings.eps_rel = 0.0
        # A tick must end in bounded time. ProxQP's default inner cap (1500) let an infeasible tick of a robot whose
        # ankle cannot hold it run for 30 s (580 000 iterations over three attempts), and 200 outer iterations let
        # TALOS pushed 30 N s forward take 10 000 on one tick; these caps bound a tick to 2 700, and that TALOS tick
        # solves in 722.
        settings.max_iter = self._max_iterations
        settings.max_iter_in = MAX_INNER_ITERATIONS
        settings.verbose = False
        # ProxQP's default test (1e-4) declares some of these QPs infeasible when a linear program finds them feasible
        # (forces of hundreds of newtons beside accelerations of units): only a certain certificate counts.
        settings.eps_primal_inf = 1e-12
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False

    # --- one tick ------------------------------------------------------------------------------------------------

    def update(self, q: np.ndarray, v: np.ndarray) -> DynamicsState:
        """Compute the tick's kinematics and dynamics at the measured ``q`` (nq), ``v`` (nv): one pass over the
        model. Numbers in, numbers out: check that ``q`` and ``v`` are finite first."""
        model, data, robot, state = self._model, self._data, self.robot, self.state
        com, upper_com, ankle_left, ankle_right, com_velocity, upper_com_velocity, upper_com_acceleration, \
            waist_rotation, joint_jacobians = self._views  # fmt: skip
        state.q, state.v = q, v
        # Pinocchio hands back copies of its M and h: kept as they come, not copied once more.
        state.mass_matrix = pin.crba(model, data, q)
        state.bias = pin.nonLinearEffects(model, data, q, v)
        # The joints' Jacobians, the CoM and the subtree CoMs in the world frame, then the upper body's Jacobian.
        pin.jacobianCenterOfMass(model, data, q, True)
        state.upper_jacobian = pin.getJacobianSubtreeCenterOfMass(model, data, robot.waist_joint_id)
        state.com[:] = com
        state.upper_com[:] = upper_com
        placements = self._placements
        for row, frame_id in enumerate(self._frame_ids):
            placements[row] = pin.updateFramePlacement(model, data, frame_id).homogeneous
        self._ankles[0], self._ankles[1] = ankle_left, ankle_right
        # The drifts J̇ v: one second-order pass with a = 0 (subtree quantities come in their joints' frames).
        pin.centerOfMass(model, data, q, v, self._zero_v, True)
        state.com_velocity[:] = com_velocity
        state.angular_momentum[:] = pin.computeCentroidalMomentum(model, data).angular
        state.trunk_angular_drift[:] = pin.getFrameClassicalAcceleration(model, data, self.trunk_frame_id, _LWA).angular
        for side, frame_id in enumerate(robot.sole_frame_ids):
            state.sole_drifts[6 * side : 6 * side + 6] = pin.getFrameClassicalAcceleration(model, data, frame_id, _LWA).vector
        kernels.dynamics_kinematics(
            joint_jacobians, placements, self._supports, self._sole_references, v, state.com, state.upper_com,
            self._masses, state.com_velocity, upper_com_velocity, upper_com_acceleration, waist_rotation, self._ankles,
            self.contacts.corners_m, state.trunk_jacobian, state.sole_jacobians, state.sole_errors,
            state.sole_velocities, state.lower_com, state.upper_com_velocity, state.upper_drift,
            state.lower_com_velocity, state.trunk_angular_velocity, state.ankle_point, state.corner_arms,
            state.corner_positions, state.contact, state.trunk_rotation, state.sole_rotations, state.sole_positions,
        )  # fmt: skip
        return state

    def pendulum_state(self) -> PendulumState:
        """The pendulum state at the last :meth:`update`'s ``q, v``, from what it computed (the same map as
        :meth:`dipmpc.Humanoid.pendulum_state`, without another pass over the model)."""
        state = self.state
        return self.robot.pendulum_state_from_motion(self._data, state.com, state.upper_com, state.com_velocity,
                                                     state.upper_com_velocity)  # fmt: skip

    def solve(self, targets: DynamicsTargets) -> DynamicsResult:
        """Solve the tick's QP at the state of the last :meth:`update` (see the module docstring)."""
        start = time.perf_counter()
        state, weights = self.state, self.weights
        nv = self._nv
        no = self._no_force
        force, arm, momentum = no, no, None
        if targets.external_force_n is not None:
            force = np.asarray(targets.external_force_n, dtype=float)
            point = np.asarray(targets.external_point_m, dtype=float)
            arm = point - self._placements[0, :3, 3]
            momentum = -_cross(point - state.com, force)
        if targets.momentum_rate is None:
            momentum_target = -self.momentum_damping_1_s * state.angular_momentum
        else:
            momentum_target = np.asarray(targets.momentum_rate, dtype=float)
        if momentum is not None:
            momentum_target = momentum_target + momentum
        com = no if targets.com_acceleration is None else targets.com_acceleration
        relative = no if targets.relative_acceleration is None else targets.relative_acceleration
        trunk_reference = self.trunk_rotation_reference if targets.trunk_rotation is None else targets.trunk_rotation
        trunk_rate = no if targets.trunk_angular_velocity is None else targets.trunk_angular_velocity
        posture_q = self.posture_reference if targets.posture_q is None else targets.posture_q
        posture_v = self._zero_joints if targets.posture_v is None else targets.posture_v
        com_weights = self._no_com_weights if targets.com_acceleration is None else self._com_weights
        relative_weight = 0.0 if targets.relative_acceleration is None else weights.relative
        before = (
            state.mass_matrix, state.bias, state.contact, state.sole_jacobians, state.sole_errors,
            state.sole_velocities, state.sole_drifts, self._sole_gains, self.contacts.generators, state.upper_jacobian,
            state.upper_drift, self._masses, self._gravity, state.trunk_jacobian, state.trunk_angular_drift,
            state.trunk_rotation, state.trunk_angular_velocity, trunk_reference, trunk_rate, self._trunk_gains, force,
            arm,
        )  # fmt: skip
        after = (
            com, relative, com_weights, relative_weight, self._trunk_weights, momentum_target, self._momentum_weights,
            state.q[7:], state.v[6:], posture_q, posture_v, self._posture_gains, self._posture_weights,
            self._generator_reference, weights.force, self.contacts.corner_floor_n, self._torque_limits,
            self._lower_limits, self._upper_limits, self._velocity_limits, self.joint_limit_horizon_s,
            _MAX_JOINT_ACCELERATION,
        )  # fmt: skip
        if self._initialised and self.closed_form:
            # The usual tick: the previous tick's active set, or one near it, is the optimum's, and the whole tick
            # is one compiled call.
            found, tau, accelerations, forces, wrenches, rate, *active_set = kernels.dynamics_tick(
                *before, state.corner_positions, state.com, *after, state.corner_arms, *self._active_set,
                _MULTIPLIER_TOLERANCE, CLOSED_FORM_ATTEMPTS,
            )  # fmt: skip
            if found:
                self._active_set = tuple(active_set)
                return DynamicsResult(tau, accelerations, forces.reshape(2, 4, 3), wrenches, rate,
                                      DynamicsStatus.SOLVED, 0, (time.perf_counter() - start) * 1e6)  # fmt: skip
        problem = kernels.dynamics_problem(*before, state.corner_positions - state.com, *after)
        tasks, gradient, equality, equality_target, low, high, rows, row_low, row_high, scale = problem[:10]
        external = problem[12]
        # ProxQP: the first tick after a reset (to build its workspace from a real problem), and the ticks whose
        # active set the closed form did not find. A warm start from a very different previous tick (a push
        # begins or ends) can make it report the problem infeasible when it is not: then solved from nothing.
        hessian = tasks.T @ tasks
        hessian[np.diag_indices_from(hessian)] += 1.0
        arrays = (hessian, gradient, equality, equality_target, rows, row_low, row_high, low, high)
        solution, status, iterations = self._solve_qp(arrays)
        if solution is None:
            solution, status, more = self._solve_qp(arrays)
            iterations += more
        if solution is None:
            # The joints' position limits can clash with the torque limits (a joint at its limit that cannot
            # brake): the torque limits are physical, the position limits' acceleration bounds a model of them.
            low[: nv - 6], high[: nv - 6] = -1e20, 1e20
            solution, status, more = self._solve_qp(arrays)
            iterations += more
            status = DynamicsStatus.RELAXED if solution is not None else DynamicsStatus.FAILED
        if solution is None:
            self._new_workspace()
            nothing = np.zeros(nv - 6)
            return DynamicsResult(nothing, np.zeros(nv), np.zeros((2, 4, 3)), np.zeros((2, 6)), np.zeros(6),
                                  DynamicsStatus.FAILED, iterations, (time.perf_counter() - start) * 1e6)  # fmt: skip
        # The next tick starts its active-set search from this solution's: started from none, it did not find the
        # optimum of a sole that a push unloads (twenty generators at zero), and every tick went to ProxQP again.
        self._active_set = _active_set_of(solution, low, high, rows, row_low, row_high, self._eps_abs)
        tau, accelerations, forces, wrenches, rate = kernels.dynamics_answer(
            solution, scale, problem[10], problem[11], self.contacts.generators, self.contacts.corner_floor_n,
            state.mass_matrix, state.bias, external, state.contact, state.corner_arms, state.corner_positions,
            state.com,
        )  # fmt: skip
        return DynamicsResult(tau, accelerations, forces.reshape(2, 4, 3), wrenches, rate, status, iterations,
                              (time.perf_counter() - start) * 1e6)  # fmt: skip

    def _solve_qp(self, arrays) -> tuple[np.ndarray | None, DynamicsStatus, int]:
        qp = self._qp
        if self._initialised:
            qp.update(*arrays)
        else:
            qp.init(*arrays)
            self._initialised = True
        qp.solve()
        results = qp.results
        iterations = int(results.info.iter)
        self.solver_status = results.info.status
        solved = results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        if not solved or not math.isfinite(results.x @ results.x):
            self._new_workspace()
            return None, DynamicsStatus.FAILED, iterations
        # The solver meets the bounds to its tolerance only: clipping makes them exact.
        return np.minimum(np.maximum(results.x, arrays[7]), arrays[8]), DynamicsStatus.SOLVED, iterations


def _active_set_of(x, low, high, rows, row_low, row_high, tolerance: float) -> tuple[np.ndarray, ...]:
    """The bounds and rows that a QP solution ``x`` meets (to ``tolerance``, relative to a bound's size), as
    :func:`~dipmpc.wholebody.kernels.active_set_qp`'s guess: ``(held, at_high, active, active_high)``."""
    at_low = x <= low + tolerance * (1.0 + np.abs(low))
    at_high = x >= high - tolerance * (1.0 + np.abs(high))
    held = np.flatnonzero(at_low | at_high)
    values = rows @ x
    row_at_low = values <= row_low + tolerance * (1.0 + np.abs(row_low))
    row_at_high = values >= row_high - tolerance * (1.0 + np.abs(row_high))
    active = np.flatnonzero(row_at_low | row_at_high)
    return held, at_high[held], active, row_at_high[active]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` of two 3-vectors, without ``np.cross``'s overhead (tens of µs on a small vector)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
