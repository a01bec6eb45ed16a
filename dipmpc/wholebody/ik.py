r"""Whole-body inverse kinematics that realises the pendulum's sub-CoM references on the robot (``docs/wholebody.md``).

One quadratic program per control tick. Its variables are the joint displacements over the tick,
:math:`\Delta q_j = \dot q_j \Delta t` (the joint velocities times the tick); the free-flyer's displacement is not a
variable but follows from the left foot staying put. With :math:`J = [B\; Q]` split into base and joint columns
and the left sole's constraint :math:`B_L \Delta q_b + Q_L \Delta q_j = e_L`,

.. math::

    \Delta q_b = B_L^{-1} (e_L - Q_L \Delta q_j), \qquad
    J \Delta q = \underbrace{(Q - B B_L^{-1} Q_L)}_{\tilde J} \Delta q_j + B B_L^{-1} e_L

(:math:`B_L`, which carries a base twist into the sole frame, is an adjoint matrix: always invertible). The QP is
then

.. math::

    \min_{\Delta q_j}\; \tfrac12 \sum_{i} w_i \lVert \tilde J_i \Delta q_j - \tilde r_i \rVert^2
        + \tfrac12 w_p \lVert \Delta q_j - (q_0 \ominus q)_j \rVert^2 + \tfrac12 \mu \lVert \Delta q_j \rVert^2

    \text{s.t.}\quad \tilde J_R \Delta q_j = \tilde e_R, \qquad \Delta q_{\min} \le \Delta q_j \le \Delta q_{\max}

- soft tasks *i*: lower-body CoM, upper-body CoM (3 rows each, m) and trunk orientation (3 rows, rad), each asking
  to close its whole error in one tick, ``r = target - current + target_velocity·Δt``;
- ``q0`` is the standing posture, μ a Levenberg-Marquardt damping (see :class:`IKWeights`);
- the equality keeps the right sole in place relative to the left one; with the base equation both soles are
  hard. The soles' errors ``e`` (``log6`` of the sole placement relative to its reference) are fed back, so the
  second-order drift of a linear step is removed on the next tick;
- the box merges the joint position limits (``q + Δq`` stays inside) and the URDF velocity limits
  (``|Δq| <= v_max Δt``).

Most ticks' QPs are solved exactly by one equality-constrained solve: the optimum with the joints that stand at a
bound held there, found by a short active-set search that starts from the previous tick's
(``WholeBodyIK._closed_form_step``). The Hessian is the damping plus the nine task rows, so that solve takes two
small Cholesky factorisations rather than a dense KKT system (:func:`dipmpc.wholebody.kernels.low_rank_equality_qp`). When
that does not find the optimum, ProxQP's dense backend solves the QP; its workspace is built once, then updated and
warm-started from its previous solution. With the arms tied the arm joints are not variables at all, so they keep
their angles exactly. In a robot loop::

    ik = WholeBodyIK(robot)                                   # soles held where they are at the standing posture
    lower, upper = robot.sub_coms_from_pendulum(sagittal_ref, frontal_ref)
    result = ik.solve(q, lower, upper)                        # result.q_ref, result.v_ref, residuals, status
    torques = ik.feedforward(result.q_ref).tau_Nm             # gravity and contact feed-forward
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import proxsuite
from scipy.linalg.lapack import dgesv as _lu_solve

from ..errors import ConfigurationError
from ..humanoid import Humanoid
from . import kernels


@dataclass(frozen=True)
class IKWeights:
    r"""Weights of the soft tasks, in the cost :math:`\tfrac12 \sum w \lVert \text{error} \rVert^2`.

    The defaults rank the tasks: a 1 mm sub-CoM error costs as much as a 0.1 rad trunk-orientation error, or a
    1 rad posture deviation of every joint. The CoM tasks therefore win wherever the robot has the joints to
    realise them, and the trunk and posture only choose among the ways of doing so.

    Attributes:
        lower_com_per_m2: Lower-body CoM task, 1/m².
        upper_com_per_m2: Upper-body CoM task, 1/m².
        trunk_per_rad2: Trunk orientation task, 1/rad².
        posture_per_rad2: Pull of every joint toward the standing posture, 1/rad² (1/m² for prismatic joints). It
            also keeps the QP strictly convex.
        lm_damping_per_rad2: Levenberg-Marquardt damping, 1/rad² per unit of task cost: every variable is damped by
            :math:`\mu = \lambda \sum_i w_i \lVert e_i \rVert^2`. It caps the step along nearly singular
            directions at about :math:`1 / (2 \sqrt{\lambda})` rad (0.16 rad by default) while a target is far or
            unreachable, and vanishes as the errors do. Being a damping of the step, not a pull, it does not move
            the converged posture.
    """

    lower_com_per_m2: float = 1e6
    upper_com_per_m2: float = 1e6
    trunk_per_rad2: float = 1e2
    posture_per_rad2: float = 1.0
    lm_damping_per_rad2: float = 10.0

    def __post_init__(self):
        for name in ("lower_com_per_m2", "upper_com_per_m2", "trunk_per_rad2", "posture_per_rad2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"IKWeights.{name} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.lm_damping_per_rad2) and self.lm_damping_per_rad2 >= 0.0):
            raise ValueError(f"IKWeights.lm_damping_per_rad2 must be >= 0, got {self.lm_damping_per_rad2!r}")


class IKStatus(str, enum.Enum):
    """How a tick of :class:`WholeBodyIK` ended."""

    SOLVED = "solved"
    """The QP was solved: ``q_ref`` realises the targets at best within the limits (see the residuals)."""
    MAX_ITERATIONS = "max_iterations"
    """The solver stopped at its iteration limit; its last iterate, clipped to the limits, is used."""
    FAILED = "failed"
    """The solver found no solution (e.g. the feet constraints clash with the joint limits): ``q_ref = q``,
    ``v_ref = 0``."""
    INVALID_INPUT = "invalid_input"
    """A NaN or infinite configuration or target: ``v_ref = 0`` and ``q_ref = q``, or the last good ``q_ref`` when
    ``q`` itself is not finite."""


@dataclass(slots=True)
class IKResult:
    """The answer of one tick of :class:`WholeBodyIK`.

    Attributes:
        q_ref: Configuration reference at the end of the tick (nq, Pinocchio order).
        v_ref: Velocity reference (nv: base twist in the base frame, m/s and rad/s; then joints, rad/s).
        lower_com_residual_m, upper_com_residual_m: What the step leaves of each sub-CoM error, target minus
            reached, to first order (3, m, world frame). Near zero when the target is reachable; for an
            unreachable target it is the distance the IK could not close.
        trunk_residual_rad: The same for the trunk orientation (3, rad, rotation vector in the trunk frame).
        foot_error_m: Larger translation error of the two soles from their reference placements at the input ``q``
            (m, the translation of ``log6``: the distance, to first order).
        status: See :class:`IKStatus`.
        iterations: ProxQP iterations; 0 when the QP was solved in closed form (most ticks).
        solve_time_us: Wall time of the whole tick (kinematics, QP, integration), µs.
    """

    q_ref: np.ndarray
    v_ref: np.ndarray
    lower_com_residual_m: np.ndarray
    upper_com_residual_m: np.ndarray
    trunk_residual_rad: np.ndarray
    foot_error_m: float
    status: IKStatus
    iterations: int
    solve_time_us: float

    @property
    def com_residual_m(self) -> float:
        """The larger of the two sub-CoM residual norms (m)."""
        return max(float(np.linalg.norm(self.lower_com_residual_m)), float(np.linalg.norm(self.upper_com_residual_m)))


@dataclass(frozen=True, slots=True)
class FootHold:
    """The references of one leg's joints that hold its foot (:meth:`WholeBodyIK.foot_hold`).

    Attributes:
        position_indices: The joints' entries in the actuated joint positions (``q[7:]``, a command's ``q_ref``).
        velocity_indices: Their entries in the actuated joint velocities (``v[6:]``, a command's ``v_ref``).
        positions: Position references (rad or m).
        velocities: Velocity references (rad/s or m/s).
    """

    position_indices: np.ndarray
    velocity_indices: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray


@dataclass(frozen=True, slots=True)
class FeedForward:
    """Joint torques that hold the robot's weight (and velocity-product forces) with both feet on the ground.

    Attributes:
        tau_Nm: Torques of the actuated joints (nv - 6, in the order of ``v[6:]``), N·m or N.
        left_wrench, right_wrench: Contact wrenches the ground applies at each sole frame's origin, axes aligned
            with the world: force (N) then moment (N·m).
        left_share: Fraction of the weight carried by the left foot, from the CoM's position between the feet.
    """

    tau_Nm: np.ndarray
    left_wrench: np.ndarray
    right_wrench: np.ndarray
    left_share: float


CLOSED_FORM_ATTEMPTS = 4
"""Sets of held joints a tick may try before leaving its QP to ProxQP (see ``WholeBodyIK._closed_form_step``)."""

MAX_INNER_ITERATIONS = 30
"""Cap of ProxQP's inner iterations per outer one; a tick usually needs 1-10 iterations in all."""

PROXIMAL_RHO = 1e-8
"""ProxQP's primal proximal parameter (in cost units per rad², next to a posture weight of 1)."""

_SOLVER_STATUS = {
    proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED: IKStatus.SOLVED,
    proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: IKStatus.MAX_ITERATIONS,
}


class WholeBodyIK:
    """Differential whole-body IK: both feet fixed, sub-CoM, trunk and posture tasks, joint limits.

    Args:
        robot: The humanoid.
        arms_tied: Lock the arm joints (the subtrees of ``config.arm_root_joints``) at their current angles
            relative to the trunk, the paper's "arms tied to the body" condition.
        dt_s: Duration of one tick (s): ``q_ref = q ⊕ v_ref·dt_s``; it turns velocity limits into step limits.
        weights: Weights of the soft tasks (:class:`IKWeights`).
        trunk_link: Link whose orientation the trunk task holds. By default the link where the upper body branches
            into the arms and the head (TALOS ``torso_2_link``, G1 ``torso_link``, iCub ``chest``).
        eps_abs: ProxQP's absolute accuracy, on the equality residual (m, rad per tick) and on the dual residual
            (cost units). With the default weights the dual residual cannot go much below 1e-8 (rounding of a
            Hessian scaled by 1e6); 1e-7 leaves at most 1e-7 rad per tick of error along the least-weighted
            directions, and in practice the soles' equality holds to 1e-8 m per tick.
        max_iterations: ProxQP's limit of outer (augmented-Lagrangian) iterations per tick; each one's inner
            Newton iterations are capped at :data:`MAX_INNER_ITERATIONS`.

    The soles' reference placements and the trunk's reference orientation are taken from the standing posture;
    :meth:`reset` takes them from another configuration.
    """

    def __init__(
        self,
        robot: Humanoid,
        arms_tied: bool = False,
        dt_s: float = 1e-3,
        weights: IKWeights | None = None,
        trunk_link: str | None = None,
        eps_abs: float = 1e-7,
        max_iterations: int = 100,
    ):
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be a positive duration in seconds, got {dt_s!r}")
        self.robot = robot
        self.arms_tied = bool(arms_tied)
        self.dt_s = float(dt_s)
        self.weights = IKWeights() if weights is None else weights
        model = robot.model
        self._model = model
        self._data = model.createData()
        self._feedforward_data = model.createData()
        self._nq, self._nv = model.nq, model.nv
        self.trunk_frame_id = trunk_frame_id(robot, trunk_link)
        self.trunk_link = model.frames[self.trunk_frame_id].name

        locked = set(robot.arm_v_indices.tolist()) if self.arms_tied else set()
        self.free_v_indices = np.array([i for i in range(6, model.nv) if i not in locked], dtype=int)
        n = self.free_v_indices.size
        # Columns of the QP: the free joints, then the right-hand side (see ``_rows``).
        self._columns = np.append(self.free_v_indices, model.nv)
        self._joint_step_slice = slice(6, None) if n == model.nv - 6 else self.free_v_indices
        self._step_bound, free_q_indices, self._lower_position, self._upper_position = _step_limits(
            model, self.free_v_indices, self.dt_s
        )
        self._step_bound_low = -self._step_bound
        contiguous = np.array_equal(free_q_indices, np.arange(free_q_indices[0], free_q_indices[0] + n))
        self._free_q_indices = slice(free_q_indices[0], free_q_indices[0] + n) if contiguous else free_q_indices
        # With one-dof joints only, q ⊖ q_standing is a plain difference of angles: skip pin.difference.
        self._one_dof_joints = all(model.nqs[j] == 1 for j in range(2, model.njoints))
        self._standing_joints = robot.q_standing[self._free_q_indices].copy() if self._one_dof_joints else None
        weights = self.weights
        total_kg, upper_kg, lower_kg = robot.total_mass_kg, robot.upper_mass_kg, robot.lower_mass_kg
        # lower = (M com - m_u upper) / m_l, and back: com = (m_l lower + m_u upper) / M.
        self._lower_from_com, self._lower_from_upper = total_kg / lower_kg, upper_kg / lower_kg
        self._com_from_lower, self._com_from_upper = lower_kg / total_kg, upper_kg / total_kg
        # Square roots of the task weights, so that the Hessian is WᵀW; the mixing matrix maps the rows (whole CoM,
        # upper CoM, trunk) onto the weighted tasks (lower CoM, upper CoM, trunk).
        self._task_sqrt_weights = np.repeat(
            np.sqrt([weights.lower_com_per_m2, weights.upper_com_per_m2, weights.trunk_per_rad2]), 3
        )
        mixing = np.eye(9)
        mixing[0:3, 0:3] *= self._lower_from_com
        mixing[0:3, 3:6] = -self._lower_from_upper * np.eye(3)
        self._task_mixing = self._task_sqrt_weights[:, None] * mixing
        self._posture_weight = weights.posture_per_rad2
        self._lm_damping = weights.lm_damping_per_rad2
        # One matrix holds every linear piece: rows 0-8 the tasks (whole CoM, upper CoM, trunk), 9-14 the left
        # sole, 15-20 the right sole; columns 0-5 the base, then the joints, and last the rows' desired change.
        self._rows = np.zeros((21, model.nv + 1))
        self._step = np.zeros(model.nv)
        half_length_m = 0.5 * (robot.config.sole_x_m[1] - robot.config.sole_x_m[0])
        self._wrench_scale = np.array([1.0, 1.0, 1.0, half_length_m**2, half_length_m**2, half_length_m**2])
        # A held joint whose multiplier is this far on the wrong side (cost per rad) is within about 1e-10 rad of the
        # exact optimum: the Hessian is at least the posture weight along every joint.
        self._multiplier_tolerance = 1e-10 * self._posture_weight
        # The joints the last closed-form step held at a bound, and whether at the upper one (reset with the workspace).
        self._no_held_joints = (np.zeros(0, dtype=int), np.zeros(0, dtype=bool))
        # What kernels.ik_tick writes each tick: the QP (Hessian, gradient, equality and its target, box), the base
        # elimination, the weighted tasks and their targets, the closed form's step, base step and residuals, and the
        # larger foot error.
        self._work = (
            np.zeros((n, n)), np.zeros(n), np.zeros((6, n)), np.zeros(6), np.zeros(n), np.zeros(n),
            np.zeros((6, n + 1)), np.zeros((9, n)), np.zeros(9), np.zeros(n), np.zeros(6), np.zeros(9), np.zeros(1),
        )  # fmt: skip
        # The trunk's, left sole's and right sole's placements and their references, and the sub-CoMs' desired
        # changes, for kernels.ik_tick.
        self._placements = np.zeros((6, 4, 4))
        self._changes = np.zeros((2, 3))
        # Which joints move the trunk and each sole (their Jacobians' nonzero columns), and a view of the Pinocchio
        # data's joint Jacobians (data.J, refilled in place by each kinematics pass).
        self._frame_supports = np.zeros((3, model.nv), dtype=bool)
        for row, frame_id in enumerate((self.trunk_frame_id, *robot.sole_frame_ids)):
            for joint in model.supports[model.frames[frame_id].parentJoint]:
                if joint > 0:
                    start = model.joints[joint].idx_v
                    self._frame_supports[row, start : start + model.joints[joint].nv] = True
        self._frame_rows = np.zeros((3, 6, model.nv))
        self._joint_jacobians = self._data.J
        self._com_from_sub_coms = np.array([self._com_from_lower, self._com_from_upper])
        # Whether ticks try the closed form before ProxQP (tests turn it off to compare the two).
        self._closed_form = True
        self._no_shift = np.zeros(3)
        self._zero_acceleration = np.zeros(model.nv)
        # accelerations(): its variables, the base and the free joints (tied arms are not variables: their
        # acceleration is zero), as columns of v and as entries of the joints' posture; the task weights per row;
        # the regularisation of the base (a tiny one) and of the joints (the posture weight).
        self._acceleration_columns = np.concatenate((np.arange(6), self.free_v_indices))
        self._acceleration_task_weights = np.repeat(
            [weights.lower_com_per_m2, weights.upper_com_per_m2, weights.trunk_per_rad2], 3
        )
        self._acceleration_regularisation = (1e-6, self._posture_weight)
        self._sole_drifts = np.zeros(12)
        self._com_terms, self._trunk_terms = np.zeros((10, 3)), np.zeros((2, 3))
        self._trunk_rotations = np.zeros((2, 3, 3))
        self._com_gains = np.array([0.0, 0.0, self._lower_from_com, self._lower_from_upper])
        self._kinematics = _Kinematics(self)
        self._legs = tuple(_leg_columns(robot, frame_id) for frame_id in robot.sole_frame_ids)

        self._eps_abs, self._max_iterations = eps_abs, max_iterations
        self.reset()

    # --- reference placements ----------------------------------------------------------------------------------

    def reset(self, q: np.ndarray | None = None) -> None:
        """Take the soles' and the trunk's reference placements from ``q`` (the standing posture by default), and
        start a new solver workspace (built here, holding ``q``, so that the next tick is as fast as any)."""
        q = self.robot.q_standing if q is None else self._check_configuration(q)
        model, data = self._model, self._data
        pin.framesForwardKinematics(model, data, q)
        self.sole_references = tuple(data.oMf[f].copy() for f in self.robot.sole_frame_ids)
        self.trunk_rotation_reference = data.oMf[self.trunk_frame_id].rotation.copy()
        self._last_q_ref = q.copy()
        self._new_workspace()
        # Building the workspace costs a few hundred µs: do it now, holding q, rather than in the first tick.
        self.solve(q, *self.robot.sub_coms(q))

    def _new_workspace(self) -> None:
        """A fresh ProxQP workspace, filled by the next tick (``init``) and updated by the ones after."""
        self._qp = proxsuite.proxqp.dense.QP(self.free_v_indices.size, 6, 0, True)
        self._held_joints = self._no_held_joints
        settings = self._qp.settings
        settings.eps_abs = self._eps_abs
        settings.eps_rel = 0.0
        # The posture weight keeps the Hessian positive definite, so ProxQP's proximal term is not needed for
        # conditioning; its default (1e-6) biases the first iterate and costs a second iteration every tick.
        settings.default_rho = PROXIMAL_RHO
        # ProxQP's default inner cap (1500) lets one bad tick run for a second; a tick must end in bounded time.
        settings.max_iter = self._max_iterations
        settings.max_iter_in = MAX_INNER_ITERATIONS
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False

    # --- one tick ------------------------------------------------------------------------------------------------

    def solve(
        self,
        q: np.ndarray,
        lower_com_m: np.ndarray | None,
        upper_com_m: np.ndarray | None,
        lower_com_velocity_m_s: np.ndarray | None = None,
        upper_com_velocity_m_s: np.ndarray | None = None,
        trunk_rotation: np.ndarray | None = None,
    ) -> IKResult:
        """One tick: the configuration and velocity references that move the sub-CoMs to their targets.

        Args:
            q: Current configuration (nq). Pass the previous ``q_ref`` to integrate the IK open loop, or the
                measured configuration to close the loop through the robot.
            lower_com_m, upper_com_m: Targets of the lower- and upper-body CoMs (3, m, world frame), e.g. from
                :meth:`Humanoid.sub_coms_from_pendulum`. ``None`` targets the sub-CoM where ``q`` has it, so that
                its velocity alone moves it: a robot loop that knows how far a sub-CoM should move over the tick
                passes that shift over ``dt_s`` as the velocity and spares a CoM computation.
            lower_com_velocity_m_s, upper_com_velocity_m_s: Feed-forward velocities of those targets (3, m/s);
                zero when omitted.
            trunk_rotation: Target orientation of the trunk link (3 x 3, world frame); the reference from
                :meth:`reset` when omitted.

        Returns:
            An :class:`IKResult`. It never holds a NaN: a bad input or a solver failure holds the posture and
            says so in ``status``.
        """
        start = time.perf_counter()
        q = self._check_configuration(q)
        lower_target = None if lower_com_m is None else self._check_vector(lower_com_m, "lower_com_m")
        upper_target = None if upper_com_m is None else self._check_vector(upper_com_m, "upper_com_m")
        dt = self.dt_s
        # The sub-CoMs' desired changes over the tick (m), rows lower and upper: the feed-forward velocities' shift,
        # plus the way to the targets given. The kernel turns them into the rows' desired changes.
        changes = self._changes
        changes[0] = self._shift(lower_com_velocity_m_s, "lower_com_velocity_m_s")
        changes[1] = self._shift(upper_com_velocity_m_s, "upper_com_velocity_m_s")
        # One sum of squares is NaN or infinite when any entry is (or the numbers are absurd): a cheap guard that
        # spares the solver a hopeless problem and keeps the tick's time bounded.
        size = q @ q + changes[0] @ changes[0] + changes[1] @ changes[1]
        if lower_target is not None:
            size += lower_target @ lower_target
        if upper_target is not None:
            size += upper_target @ upper_target
        if not math.isfinite(size):
            return self._fail(q, start, inputs_finite=False)
        model, data, robot, nv = self._model, self._data, self.robot, self._nv
        rows = self._rows

        # One pass computes the joint placements, the joint Jacobians and the subtree CoMs and their Jacobians.
        # Rows 0-2 hold the whole-body CoM, whose change the lower and the upper CoM's fix; the task mixing matrix
        # turns it into the lower CoM's row later, in one product with the weights.
        rows[0:3, :nv] = pin.jacobianCenterOfMass(model, data, q, True)
        rows[3:6, :nv] = pin.getJacobianSubtreeCenterOfMass(model, data, robot.waist_joint_id)
        if lower_target is not None or upper_target is not None:
            upper_com = data.com[robot.waist_joint_id]  # jacobianCenterOfMass leaves subtree CoMs in the world frame
            if upper_target is not None:
                changes[1] += upper_target - upper_com
            if lower_target is not None:
                changes[0] += lower_target - (self._lower_from_com * data.com[0] - self._lower_from_upper * upper_com)

        # The trunk's and the soles' Jacobians and errors to their references are the kernel's to compute, from
        # these placements and the joints' Jacobians. The references are read each tick (a few hundred ns), so that
        # one a user assigns to sole_references or trunk_rotation_reference takes effect.
        placements = self._placements
        placements[0] = pin.updateFramePlacement(model, data, self.trunk_frame_id).homogeneous
        placements[1, :3, :3] = self.trunk_rotation_reference if trunk_rotation is None else trunk_rotation
        (left, right), (left_reference, right_reference) = robot.sole_frame_ids, self.sole_references
        placements[2] = pin.updateFramePlacement(model, data, left).homogeneous
        placements[3] = left_reference.homogeneous
        placements[4] = pin.updateFramePlacement(model, data, right).homogeneous
        placements[5] = right_reference.homogeneous

        if self._standing_joints is None:
            posture_step = pin.difference(model, q, robot.q_standing)[self._joint_step_slice]
        else:
            posture_step = self._standing_joints - q[self._free_q_indices]
        # The kernel eliminates the base through the left sole (module docstring; B_L⁻¹ is the inverse adjoint of the
        # sole's base columns). The last column rides along, so one product reduces the Jacobians and the desired
        # changes together. Most ticks' QPs are then solved exactly (_closed_form_step); the first tick after a
        # reset (or a failure) goes to ProxQP regardless, to build its workspace from a real problem.
        work = self._work
        held, at_high = self._held_joints
        found, held, at_high = kernels.ik_tick(
            rows, changes, self._com_from_sub_coms, placements, self._joint_jacobians, self._frame_supports,
            self._frame_rows, self._columns, self._task_mixing, posture_step, self._posture_weight, self._lm_damping,
            q[self._free_q_indices], self._step_bound, self._lower_position, self._upper_position, held, at_high,
            self._multiplier_tolerance, CLOSED_FORM_ATTEMPTS, self._initialised and self._closed_form,
            self._task_sqrt_weights, *work,
        )  # fmt: skip
        hessian, gradient, equality, equality_target, low, high, base, tasks, task_targets = work[:9]
        step, base_step, residuals, foot_error = work[9:]
        joint_step = None
        if found:
            self._held_joints = held, at_high
            joint_step = step
        if joint_step is not None:
            status, iterations = IKStatus.SOLVED, 0
            residuals = residuals.copy()  # the result keeps them; the workspace is the next tick's
        else:
            qp = self._qp
            if self._initialised:
                qp.update(hessian, gradient, equality, equality_target.copy(), None, None, None, low, high)
            else:
                qp.init(hessian, gradient, equality, equality_target.copy(), None, None, None, low, high)
                self._initialised = True
            qp.solve()
            results = qp.results
            joint_step = results.x
            status, iterations = _SOLVER_STATUS.get(results.info.status, IKStatus.FAILED), results.info.iter
            # A solved problem has a finite solution; an interrupted one may not.
            interrupted = status is IKStatus.MAX_ITERATIONS
            if status is IKStatus.FAILED or (interrupted and not math.isfinite(joint_step @ joint_step)):
                return self._fail(q, start)
            # The solver meets the box to its tolerance only; clipping makes the limits exact.
            joint_step = np.minimum(np.maximum(joint_step, low), high)
            base_step, residuals = kernels.ik_step_result(
                base, tasks, task_targets, joint_step, self._task_sqrt_weights
            )
        step = self._step
        step[:6] = base_step
        step[self._joint_step_slice] = joint_step
        q_ref = pin.integrate(model, q, step)
        self._last_q_ref = q_ref
        return IKResult(
            q_ref=q_ref,
            v_ref=step / dt,
            lower_com_residual_m=residuals[0:3],
            upper_com_residual_m=residuals[3:6],
            trunk_residual_rad=residuals[6:9],
            foot_error_m=float(foot_error[0]),
            status=status,
            iterations=iterations,
            solve_time_us=(time.perf_counter() - start) * 1e6,
        )

    def _closed_form_step(
        self,
        tasks: np.ndarray,
        damping: float,
        gradient: np.ndarray,
        equality: np.ndarray,
        equality_target: np.ndarray,
        low: np.ndarray,
        high: np.ndarray,
    ) -> np.ndarray | None:
        r"""The tick's exact QP solution when a few linear solves find it, else ``None`` (ProxQP's turn).

        The QP is :math:`\min \tfrac12 x^T H x + g^T x` s.t. :math:`A x = b` and the box, with :math:`H = T^T T +
        \mu I` (``tasks`` T, 9 x n, and ``damping`` μ > 0). A short primal-dual active-set search: with a set of
        joints held at one of their bounds, :math:`x_h = \text{bound}_h`, what is left is an equality-constrained QP
        in the other joints, solved exactly (``A``, the right sole's reduced rows, has full rank unless the right
        leg is singular, which the solve reports). Its solution is the optimum of the whole convex QP when every
        other joint is strictly inside the box and each held joint's multiplier ``z`` pushes against its bound (``z
        >= 0`` at an upper bound, ``<= 0`` at a lower one, to a tolerance worth 1e-10 rad): the KKT conditions. The
        search starts from the previous tick's held joints (a joint standing at its position limit, like TALOS's
        grippers, stays held); if they no longer fit, from none, then it releases the joints pulling away from their
        bound and holds those that left the box; after :data:`CLOSED_FORM_ATTEMPTS` sets it gives up. Exact
        rather than to ProxQP's tolerance, and no iterations. Step units: rad (m for prismatic joints).
        """
        held, at_high = self._held_joints
        found, step, held, at_high = kernels.closed_form_step(
            tasks, damping, gradient, equality, equality_target, low, high, held, at_high, self._multiplier_tolerance,
            CLOSED_FORM_ATTEMPTS,
        )  # fmt: skip
        if not found:
            return None
        self._held_joints = held, at_high
        return step

    def _shift(self, velocity, name: str) -> np.ndarray:
        """How far a feed-forward velocity (3, m/s; ``None`` for none) moves a target over the tick (m)."""
        return self._no_shift if velocity is None else self.dt_s * self._check_vector(velocity, name)

    def _fail(self, q: np.ndarray, start: float, inputs_finite: bool = True) -> IKResult:
        """The safe answer when no step came out: hold at rest, at ``q`` or, if ``q`` itself is not finite, at the
        last good reference. ``inputs_finite=False`` reports that the tick's inputs were not finite."""
        iterations = self._qp.results.info.iter
        # The solver's warm start may now hold NaNs: the next tick starts from a fresh workspace.
        self._new_workspace()
        nothing = np.zeros(3)
        return IKResult(
            q_ref=(q if np.isfinite(q).all() else self._last_q_ref).copy(),
            v_ref=np.zeros(self._nv),
            lower_com_residual_m=nothing,
            upper_com_residual_m=nothing,
            trunk_residual_rad=nothing,
            foot_error_m=0.0,
            status=IKStatus.FAILED if inputs_finite else IKStatus.INVALID_INPUT,
            iterations=iterations,
            solve_time_us=(time.perf_counter() - start) * 1e6,
        )

    # --- feed-forward torques ------------------------------------------------------------------------------------

    # --- holding a foot ------------------------------------------------------------------------------------------

    def foot_hold(self, q: np.ndarray, v: np.ndarray, foot: int) -> FootHold:
        """Joint references of one leg that keep its sole at its reference placement, given the rest of the body.

        With the base and the other joints where ``q, v`` (measured) have them, the leg's joints are moved by one
        Newton step of the sole's placement error and given the velocities that keep the sole still: what a
        joint impedance needs to pin a foot that carries too little weight to hold by friction.

        Args:
            q: Configuration (nq).
            v: Velocity (nv).
            foot: 0 for the left sole, 1 for the right (the order of ``robot.sole_frame_ids``).

        Returns:
            A :class:`FootHold`: the leg's joints and their references.
        """
        q = self._check_configuration(q)
        kinematics = self._kinematics.at(q)
        frame_id, reference = self.robot.sole_frame_ids[foot], self.sole_references[foot]
        placement = kinematics.data.oMf[frame_id]
        rotation = placement.rotation
        # Placement error and Jacobian in world-aligned axes at the sole, as the kinematics keep them.
        error = np.concatenate([reference.translation - placement.translation,
                                rotation @ pin.log3(rotation.T @ reference.rotation)])  # fmt: skip
        jacobian = kinematics.soles[6 * foot : 6 * foot + 6]
        columns, positions = self._legs[foot]
        leg = jacobian[:, columns]
        moving = jacobian @ v - leg @ v[columns]  # the sole's velocity from everything but the leg
        # Damped least squares: exact for a six-joint leg away from singularity, bounded near a straight knee.
        right_sides = np.empty((6, 2))
        right_sides[:, 0], right_sides[:, 1] = error, -moving
        _, _, solution, info = _lu_solve(leg @ leg.T + _FOOT_HOLD_DAMPING, right_sides)
        steps = leg.T @ solution if info == 0 else np.zeros((columns.size, 2))  # singular: hold the leg as it is
        return FootHold(positions - 7, columns - 6, q[positions] + steps[:, 0], steps[:, 1])

    def shared_kinematics(self, q: np.ndarray) -> _Kinematics:
        """The position-level kinematics at ``q`` that :meth:`accelerations` and :meth:`feedforward` share (computed
        once per configuration; read them, do not modify them): sub-CoMs, ankle point, sole and task Jacobians."""
        return self._kinematics.at(self._check_configuration(q))

    def feedforward(self, q: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None) -> FeedForward:
        r"""Joint torques and contact wrenches that produce the acceleration ``a`` (zero by default) at ``(q, v)``.

        Solves :math:`\mathrm{rnea}(q, v, a) = S^T \tau + J_L^T f_L + J_R^T f_R` (``J`` the sole Jacobians with
        world-aligned axes): the six free-flyer rows fix the total contact wrench, which is shared between the
        feet as the weighted least-norm solution

        .. math:: f = D A^T (A D A^T)^{-1} b_{\text{base}}, \qquad A = [J_{L,\text{base}}^T\; J_{R,\text{base}}^T],
            \quad D = \operatorname{diag}(\alpha_L W, (1-\alpha_L) W)

        with :math:`\alpha_L` the position of the CoM's ground projection on the segment from the right to the left
        sole (clamped to [0, 1]; a foot under no load gets no wrench), and ``W`` weighting moments by the square of
        the sole's half-length so that a foot takes moments of the size its sole can bear. The actuated rows then
        give τ.

        Args:
            q: Configuration (nq), typically the ``q_ref`` of the tick.
            v: Velocity (nv); zero when omitted (pure gravity compensation).
            a: Acceleration (nv), e.g. that of the IK's references; zero when omitted.

        The kinematics at ``q`` are shared with :meth:`accelerations` called at the same ``q`` (see
        :class:`_Kinematics`). Numbers in, numbers out: a non-finite ``q`` or ``v`` gives non-finite torques, so
        check them first.
        """
        q = self._check_configuration(q)
        model, data = self._model, self._feedforward_data
        if v is None and a is None:
            dynamics = pin.computeGeneralizedGravity(model, data, q).copy()
        else:
            velocity = self._zero_acceleration if v is None else self._check_tangent(v, "v")
            acceleration = self._zero_acceleration if a is None else self._check_tangent(a, "a")
            dynamics = pin.rnea(model, data, q, velocity, acceleration).copy()
        kinematics = self._kinematics.at(q)
        left_x, left_y, right_x, right_y = kinematics.sole_xy
        com_x, com_y = kinematics.com_xy
        across_x, across_y = left_x - right_x, left_y - right_y
        along = ((com_x - right_x) * across_x + (com_y - right_y) * across_y) / (across_x**2 + across_y**2)
        share = min(max(along, 0.0), 1.0)
        tau, wrenches = kernels.contact_split(
            dynamics, kinematics.contact_base, kinematics.sole_joint_columns_t, self._wrench_scale, share
        )
        return FeedForward(tau_Nm=tau, left_wrench=wrenches[:6], right_wrench=wrenches[6:], left_share=share)

    # --- accelerations --------------------------------------------------------------------------------------------

    def accelerations(
        self,
        q: np.ndarray,
        v: np.ndarray,
        lower_com_acceleration: np.ndarray,
        upper_com_acceleration: np.ndarray,
        posture_gains: tuple[float, float] = (25.0, 10.0),
        trunk_gains: tuple[float, float] = (100.0, 20.0),
        com_references: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
        com_gains: tuple[float, float] = (100.0, 20.0),
    ) -> np.ndarray:
        r"""Joint-space accelerations (nv) that give the sub-CoMs the accelerations asked for, feet fixed.

        With ``com_references = (lower_m, upper_m, lower_m_s, upper_m_s)``, positions and velocities the sub-CoMs
        should have now, a PD law with ``com_gains`` (1/s², 1/s) adds the pull of the actual sub-CoMs onto them.

        The acceleration-level counterpart of :meth:`solve`, for the feed-forward of the planned motion:

        .. math:: \min_a \sum_{i \in \{l, u\}} w_c \| J_i a + \dot J_i v - \ddot c_i \|^2
            + w_t \| J_t a + \dot J_t v - \dot\omega_t \|^2 + w_p \| a_j - a_p \|^2
            \quad \text{s.t.} \quad J_f a + \dot J_f v = 0,

        with the trunk's angular acceleration ``ω̇_t`` and the joints' ``a_p`` from PD laws (``(stiffness 1/s²,
        damping 1/s)`` gains) towards the trunk's reference orientation and the standing posture. Same weights
        as :meth:`solve`; arms tied stay still. Returns accelerations in Pinocchio's tangent space (m/s², rad/s²).

        The position-level kinematics at ``q`` are computed once and shared with :meth:`feedforward` at the same
        ``q``; only the velocity-dependent drifts are computed here.
        """
        q = self._check_configuration(q)
        v = self._check_tangent(v, "v")
        model, data, nv = self._model, self._feedforward_data, self._nv
        waist = self.robot.waist_joint_id
        kinematics = self._kinematics.at(q)
        # The drifts J̇v: one second-order pass (it runs the forward kinematics with v and a = 0 itself).
        pin.centerOfMass(model, data, q, v, self._zero_acceleration, True)
        com_terms = self._com_terms
        com_terms[0] = data.acom[0]
        # centerOfMass leaves subtree accelerations in their joint's frame (the kernel rotates it).
        com_terms[1] = data.acom[waist]
        com_terms[2] = lower_com_acceleration
        com_terms[3] = upper_com_acceleration
        gains = self._com_gains
        if com_references is None:
            gains[0] = gains[1] = 0.0
        else:
            com_terms[4], com_terms[5], com_terms[6], com_terms[7] = com_references
            gains[0], gains[1] = com_gains
        com_terms[8], com_terms[9] = kinematics.lower_com, kinematics.upper_com
        trunk_rotations, trunk_terms = self._trunk_rotations, self._trunk_terms
        trunk_rotations[0], trunk_rotations[1] = kinematics.trunk_rotation, self.trunk_rotation_reference
        trunk_terms[0] = pin.getFrameVelocity(model, data, self.trunk_frame_id, pin.LOCAL).angular
        trunk_terms[1] = pin.getFrameClassicalAcceleration(model, data, self.trunk_frame_id, pin.LOCAL).angular
        drifts = self._sole_drifts
        left, right = self.robot.sole_frame_ids
        drifts[:6] = pin.getFrameClassicalAcceleration(model, data, left, pin.LOCAL_WORLD_ALIGNED).vector
        drifts[6:] = pin.getFrameClassicalAcceleration(model, data, right, pin.LOCAL_WORLD_ALIGNED).vector
        # The QP in the m variables (all of v unless arms are tied), the soles' constraints J_f a = -J̇_f v exact.
        columns = self._acceleration_columns
        solution = kernels.acceleration_solve(
            kinematics.tasks, kinematics.soles, columns, self._acceleration_task_weights,
            *self._acceleration_regularisation, self._posture_weight, v, com_terms, data.oMi[waist].rotation, gains,
            trunk_rotations, trunk_terms, trunk_gains[0], trunk_gains[1], kinematics.posture_difference,
            posture_gains[0], posture_gains[1], drifts,
        )  # fmt: skip
        if not math.isfinite(solution @ solution):
            raise np.linalg.LinAlgError("Singular matrix")
        if solution.size == nv:
            return solution
        accelerations = np.zeros(nv)
        accelerations[columns] = solution
        return accelerations

    # --- input checks --------------------------------------------------------------------------------------------

    def _check_tangent(self, x, name: str) -> np.ndarray:
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (self._nv,):
            return x
        x = np.asarray(x, dtype=float)
        if x.shape != (self._nv,):
            raise ValueError(f"{name} must have shape ({self._nv},) for {self.robot.name}, got {x.shape}")
        return x

    def _check_configuration(self, q) -> np.ndarray:
        if type(q) is np.ndarray and q.dtype == np.float64 and q.shape == (self._nq,):
            return q  # the robot loop's fast path
        q = np.asarray(q, dtype=float)
        if q.shape != (self._nq,):
            raise ValueError(f"q must have shape ({self._nq},) for {self.robot.name}, got {q.shape}")
        return q

    @staticmethod
    def _check_vector(x, name: str) -> np.ndarray:
        if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (3,):
            return x
        x = np.asarray(x, dtype=float)
        if x.shape != (3,):
            raise ValueError(f"{name} must be a 3-vector (m or m/s, world frame), got shape {x.shape}")
        return x


class _Kinematics:
    """The position-level kinematics at one configuration that :meth:`WholeBodyIK.accelerations` and
    :meth:`WholeBodyIK.feedforward` need, computed once per configuration.

    A robot loop calls both with the same measured ``q`` every tick; :meth:`at` recomputes only when ``q``'s
    value changed since the last call (compared byte for byte, so an array modified in place is seen), and
    keeps copies, not views into a Pinocchio data that other computations overwrite.

    Attributes, world frame unless said otherwise:
        data: The Pinocchio data of the pass (joint and sole placements, joint Jacobians at ``q``).
        tasks: Rows of the acceleration tasks (9 x nv): lower-CoM and upper-CoM Jacobians (m per unit of v), then
            the trunk's angular Jacobian (rad, trunk frame).
        soles: Left then right sole Jacobians, world-aligned axes at the sole (12 x nv).
        contact_base: Their base columns transposed, ``[J_L,base^T  J_R,base^T]`` (6 x 12).
        sole_joint_columns_t: Their joint columns transposed (nv - 6 x 12).
        lower_com, upper_com: Sub-CoMs (3, m), the rows of ``sub_coms`` (2 x 3).
        ankle_point: Mid-point of the two ankle joints (3, m): the pendulum's pivot.
        com_xy, sole_xy: Ground projections of the whole CoM and of the two soles' origins (floats, m).
        trunk_rotation: Orientation of the trunk link (3 x 3).
        posture_difference: ``(q_standing ⊖ q)`` of the joints (nv - 6, rad).
    """

    def __init__(self, ik: "WholeBodyIK"):
        model, robot = ik._model, ik.robot
        # The feed-forward's data: the robot loop computes these kinematics, the drifts and the inverse dynamics at
        # the same q, one after the other, and one Pinocchio data keeps less memory in the cache than two. What is
        # read after those passes (sole placements, Jacobians) is copied here or not touched by them.
        self._model, self.data, self._robot = model, ik._feedforward_data, robot
        self._lower_from_com, self._lower_from_upper = ik._lower_from_com, ik._lower_from_upper
        self._trunk_frame_id = ik.trunk_frame_id
        self._frame_supports, self._trunk_rows = ik._frame_supports, np.zeros((6, model.nv))
        self._joint_jacobians = self.data.J
        self._standing_joints = robot.q_standing[7:].copy() if ik._one_dof_joints else None
        self._key: bytes | None = None
        self.tasks = np.zeros((9, model.nv))
        self.soles = np.zeros((12, model.nv))
        self.contact_base = self.soles[:, :6].T
        self.sole_joint_columns_t = self.soles[:, 6:].T
        self.sub_coms = np.zeros((2, 3))
        self.lower_com, self.upper_com = self.sub_coms  # views: rows of sub_coms
        self.ankle_point = np.zeros(3)
        self.com_xy = (0.0, 0.0)
        self.sole_xy = (0.0, 0.0, 0.0, 0.0)
        self.trunk_rotation = np.eye(3)
        self.posture_difference = np.zeros(model.nv - 6)

    def at(self, q: np.ndarray) -> "_Kinematics":
        """These kinematics at ``q`` (nq, a float64 array), computed if ``q`` differs from the last call's."""
        key = q.tobytes()
        if key == self._key:
            return self
        model, data, robot = self._model, self.data, self._robot
        waist = robot.waist_joint_id
        # One pass: joint placements and Jacobians, and the subtree CoMs (world frame) with their Jacobians.
        com_jacobian = pin.jacobianCenterOfMass(model, data, q, True)
        upper_jacobian = pin.getJacobianSubtreeCenterOfMass(model, data, waist)
        com = data.com[0]
        self.com_xy = (float(com[0]), float(com[1]))
        left_ankle, right_ankle = robot.ankle_joint_ids
        kernels.sub_com_kinematics(
            com_jacobian, upper_jacobian, com, data.com[waist], data.oMi[left_ankle].translation,
            data.oMi[right_ankle].translation, self._lower_from_com, self._lower_from_upper, self.tasks,
            self.lower_com, self.upper_com, self.ankle_point,
        )  # fmt: skip
        left, right = robot.sole_frame_ids
        trunk = pin.updateFramePlacement(model, data, self._trunk_frame_id).homogeneous
        left_placement = pin.updateFramePlacement(model, data, left).homogeneous
        right_placement = pin.updateFramePlacement(model, data, right).homogeneous
        self.trunk_rotation[:] = trunk[:3, :3]
        self.sole_xy = (float(left_placement[0, 3]), float(left_placement[1, 3]), float(right_placement[0, 3]),
                        float(right_placement[1, 3]))  # fmt: skip
        trunk_rows, supports, joint_jacobians = self._trunk_rows, self._frame_supports, self._joint_jacobians
        kernels.frame_jacobian(joint_jacobians, trunk, supports[0], True, trunk_rows)
        self.tasks[6:9] = trunk_rows[3:6]
        kernels.frame_jacobian(joint_jacobians, left_placement, supports[1], False, self.soles[0:6])
        kernels.frame_jacobian(joint_jacobians, right_placement, supports[2], False, self.soles[6:12])
        if self._standing_joints is None:
            self.posture_difference[:] = pin.difference(model, q, robot.q_standing)[6:]
        else:  # one-dof joints only: a plain difference of angles
            np.subtract(self._standing_joints, q[7:], out=self.posture_difference)
        self._key = key
        return self

# Damping (m², rad²) of the least-squares leg inversion of foot_hold.
_FOOT_HOLD_DAMPING = 1e-8 * np.eye(6)


def _leg_columns(robot: Humanoid, sole_frame_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Velocity indices (into v) and configuration indices (into q) of the joints between the floating base and a
    sole, which must be revolute or prismatic."""
    model = robot.model
    # model.supports: the joints from the root to a joint; 0 is the universe, 1 the floating base.
    joints = [j for j in model.supports[model.frames[sole_frame_id].parentJoint] if j > 1]
    for j in joints:
        if model.joints[j].nq != 1 or model.joints[j].nv != 1:
            raise ConfigurationError(
                f"{robot.name}: leg joint {model.names[j]!r} is not revolute or prismatic "
                f"({model.joints[j].shortname()}); make it a revolute joint with limits in the URDF"
            )
    return np.array([model.joints[j].idx_v for j in joints]), np.array([model.joints[j].idx_q for j in joints])


def trunk_frame_id(robot: Humanoid, trunk_link: str | None = None) -> int:
    """The frame of ``trunk_link``, or of the link where the arms and the head branch off the upper body."""
    model = robot.model
    if trunk_link is not None:
        if not model.existBodyName(trunk_link):
            bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
            raise ConfigurationError(
                f"trunk_link {trunk_link!r} is not a link of {robot.name}; pick one of the upper body's links, "
                f"e.g. {', '.join(bodies[-8:])}"
            )
        return model.getBodyId(trunk_link)
    head_joint = model.frames[model.getBodyId(robot.config.head_link)].parentJoint
    branches = [model.parents[model.getJointId(root)] for root in robot.config.arm_root_joints] + [head_joint]

    def chain(joint: int) -> list[int]:
        joints = []
        while joint > 0:
            joints.append(joint)
            joint = model.parents[joint]
        return joints

    common = set(chain(branches[0])).intersection(*map(chain, branches[1:]))
    # The deepest common joint that still lies in the upper body; the waist itself when nothing is deeper.
    upper = set(robot.subtree_joint_ids(robot.waist_joint_id))
    trunk_joint = max((j for j in common if j in upper), key=lambda j: len(chain(j)), default=robot.waist_joint_id)
    for frame_id, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY and frame.parentJoint == trunk_joint:
            return frame_id
    raise ConfigurationError(f"{robot.name}: the trunk joint {model.names[trunk_joint]!r} carries no link")


def _step_limits(model: pin.Model, free_v_indices: np.ndarray, dt_s: float):
    """Per-tick step bounds of the free joints: ``(|Δq| bound, q index, lower and upper position limit)`` each.

    A URDF velocity limit of zero or less means "not given" (urdfdom's default), not "locked": no bound. Only
    one-dof joints have position limits; the others (continuous, spherical) get ±inf, which makes their q index,
    here 0, irrelevant.
    """
    bound = np.full(free_v_indices.size, np.inf)
    q_indices = np.zeros(free_v_indices.size, dtype=int)
    lower, upper = np.full(free_v_indices.size, -np.inf), np.full(free_v_indices.size, np.inf)
    for column, v_index in enumerate(free_v_indices):
        limit = model.velocityLimit[v_index]
        if limit > 0.0 and math.isfinite(limit):
            bound[column] = limit * dt_s
        joint = next(j for j in range(1, model.njoints) if model.idx_vs[j] <= v_index < model.idx_vs[j] + model.nvs[j])
        if model.nqs[joint] == 1 and model.nvs[joint] == 1:
            q_index = q_indices[column] = model.idx_qs[joint]
            lower[column], upper[column] = model.lowerPositionLimit[q_index], model.upperPositionLimit[q_index]
    return bound, q_indices, lower, upper
