"""The robot-loop balance controller: mapping → MPC → whole-body IK → joint impedance (DESIGN §4).

Each :meth:`BalanceController.step` maps the measured state onto the pendulum, re-plans with the MPC every few
ticks, turns the plan's reference for the next tick into sub-CoM targets, realises them with one whole-body IK
step, and returns joint position/velocity references with feed-forward torques for the robot's joint impedance
``τ = τ_ff + kp (q_ref - q) + kd (v_ref - q̇)``. It never returns NaN and never raises on a bad numeric state:
it holds its last safe command and says so in the status.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .humanoid import Humanoid
from .ik import WholeBodyIK
from .mapping import PendulumState
from .mpc import PLANES, BalanceMPC, Plan, PlanStatus

STRATEGIES = ("pd", "ankle", "hip", "full")
# Default joint impedance: stiffness of 10 N m/rad per N m of effort limit, damping 0.05 s of that.
DEFAULT_STIFFNESS_PER_EFFORT = 10.0
DEFAULT_DAMPING_TIME_S = 0.05
# Beyond these the robot is considered fallen: the controller stops balancing and holds still.
FALL_LEAN_RAD = 0.6


class ControllerMode:
    BALANCING = "balancing"  # mapping, MPC and IK ran
    STANDING = "standing"  # the pd baseline: holding the standing posture
    HOLDING = "holding"  # a step failed or its input was not finite: the last safe command is held
    FALLEN = "fallen"  # the pendulum leans beyond recovery: holding, no more balancing


@dataclass(frozen=True)
class ControllerStatus:
    """What a tick did: ``mode`` (see :class:`ControllerMode`), the MPC's and the IK's statuses, and why."""

    mode: str
    mpc: str | None = None
    ik: str | None = None
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.mode in (ControllerMode.BALANCING, ControllerMode.STANDING)


@dataclass(frozen=True)
class Command:
    """References for the joint impedance, per actuated joint in Pinocchio's order.

    Attributes:
        q_ref: Joint positions (nv - 6; rad or m).
        v_ref: Joint velocities (nv - 6; rad/s or m/s).
        tau_ff: Feed-forward torques, gravity and contact (nv - 6; N m or N).
        status: What this tick did.
        pendulum: The measured pendulum state (``None`` if it could not be computed).
        plan: The current MPC plan (``None`` for ``pd`` or before the first plan).
        configuration_ref: The whole reference configuration (nq) the IK reached, base included.
        compute_time_s: Wall time of the tick.
    """

    q_ref: np.ndarray
    v_ref: np.ndarray
    tau_ff: np.ndarray
    status: ControllerStatus
    pendulum: PendulumState | None = None
    plan: Plan | None = None
    configuration_ref: np.ndarray | None = None
    compute_time_s: float = 0.0


def _finite(*vectors: np.ndarray) -> bool:
    """Whether every entry is finite: a sum of squares is NaN or infinite when any entry is (or when the numbers
    are absurd, beyond 1e150, which a robot loop must not command either). ~1 µs against ~5 for ``np.isfinite``."""
    return all(math.isfinite(float(vector @ vector)) for vector in vectors)


@dataclass
class _Hold:
    q_ref: np.ndarray
    v_ref: np.ndarray
    tau_ff: np.ndarray
    configuration: np.ndarray = field(default=None)


class BalanceController:
    """Balance a humanoid with the reconfigurable-pendulum MPC.

    Args:
        robot: The humanoid.
        strategy: ``"full"`` (leans and mass shifts), ``"hip"`` (leans), ``"ankle"`` (one lean), or ``"pd"``
            (the naive baseline: the same joint impedance holding the standing posture, no balance control).
        arms_tied: Lock the arm joints to the trunk (the paper's second condition).
        tick_s: Control period (s).
        mpc_every: Re-plan every this many ticks (the MPC's 10 ms at a 1 kHz tick by default).
        stiffness_nm_rad, damping_nms_rad: Joint impedance gains (nv - 6); by default proportional to each
            joint's effort limit. The robot's joint controller (or :meth:`dipmpc.sim.Simulation.set_joint_gains`)
            applies them.
        mpc_options: Passed to :meth:`BalanceMPC.for_robot` (``horizon_s``, ``dt_s``, ``weights``, ...).
        ik_options: Passed to :class:`WholeBodyIK`.
        foot_hold_share: A foot carrying less than this share of the weight (0 to 0.5) gives its leg over, in
            proportion, from balancing the body to holding the foot in place (:meth:`WholeBodyIK.foot_hold`); 0
            turns that off.
    """

    def __init__(
        self,
        robot: Humanoid,
        strategy: str = "full",
        arms_tied: bool = False,
        tick_s: float = 1e-3,
        mpc_every: int = 10,
        stiffness_nm_rad: np.ndarray | None = None,
        damping_nms_rad: np.ndarray | None = None,
        mpc_options: dict | None = None,
        ik_options: dict | None = None,
        foot_hold_share: float = 0.5,
    ):
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
        if not (math.isfinite(tick_s) and tick_s > 0):
            raise ValueError(f"tick_s must be a positive duration in seconds, got {tick_s!r}")
        if not (math.isfinite(foot_hold_share) and 0.0 <= foot_hold_share <= 0.5):
            raise ValueError(f"foot_hold_share must be a share of the weight in [0, 0.5], got {foot_hold_share!r}")
        if int(mpc_every) < 1:
            raise ValueError(f"mpc_every must be a positive number of ticks, got {mpc_every!r}")
        self.robot = robot
        self.strategy = strategy
        self.arms_tied = bool(arms_tied)
        self.tick_s = float(tick_s)
        self.mpc_every = int(mpc_every)
        self.foot_hold_share = float(foot_hold_share)
        model = robot.model
        effort = model.effortLimit[6:]
        self.stiffness_nm_rad = (
            DEFAULT_STIFFNESS_PER_EFFORT * effort if stiffness_nm_rad is None else np.asarray(stiffness_nm_rad, float)
        )
        self.damping_nms_rad = (
            DEFAULT_DAMPING_TIME_S * self.stiffness_nm_rad if damping_nms_rad is None
            else np.asarray(damping_nms_rad, float)
        )  # fmt: skip
        for name, gains in (("stiffness_nm_rad", self.stiffness_nm_rad), ("damping_nms_rad", self.damping_nms_rad)):
            if gains.shape != (model.nv - 6,):
                raise ValueError(f"{name} must have shape ({model.nv - 6},) for {robot.name}, got {gains.shape}")
        self.ik = WholeBodyIK(robot, arms_tied=self.arms_tied, dt_s=self.tick_s, **(ik_options or {}))
        mpc_options = {"cop_margin_m": self.cop_margin_fraction * (robot.config.sole_x_m[1] - robot.config.sole_x_m[0]),
                       **(mpc_options or {})}  # fmt: skip
        self.mpc = None if strategy == "pd" else BalanceMPC.for_robot(robot, strategy, **mpc_options)
        self._standing_tau = self.ik.feedforward(robot.q_standing).tau_Nm.copy()
        self.reset()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start over from configuration ``q`` (the standing posture by default)."""
        robot = self.robot
        q = robot.q_standing.copy() if q is None else np.array(q, dtype=float)
        self.ik.reset(robot.q_standing)
        self._configuration_ref = q.copy()
        self._plan: Plan | None = None
        self._plan_state: PendulumState | None = None
        self._planned_by_tick: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._ticks_since_plan = 0
        self._tick = 0
        self._fallen = False
        self._hold = _Hold(robot.q_standing[7:].copy(), np.zeros(robot.model.nv - 6), self._standing_tau.copy(),
                           robot.q_standing.copy())  # fmt: skip

    def step(self, q: np.ndarray, v: np.ndarray) -> Command:
        """One control tick from the measured configuration ``q`` (nq) and velocity ``v`` (nv)."""
        start = time.perf_counter()
        model = self.robot.model
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (model.nq,) or v.shape != (model.nv,):
            raise ValueError(f"q and v must have shapes ({model.nq},) and ({model.nv},), got {q.shape} and {v.shape}")
        self._tick += 1
        if not _finite(q, v):
            return self._holding("the measured state is not finite", start)
        if self.strategy == "pd":
            return Command(self._hold.q_ref, self._hold.v_ref, self._hold.tau_ff,
                           ControllerStatus(ControllerMode.STANDING), configuration_ref=self._hold.configuration,
                           compute_time_s=time.perf_counter() - start)  # fmt: skip
        try:
            return self._balance(q, v, start)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as error:
            return self._holding(f"the tick failed: {error}", start)

    def _balance(self, q: np.ndarray, v: np.ndarray, start: float) -> Command:
        robot = self.robot
        state = robot.pendulum_state(q, v)
        if self._fallen or abs(state.sagittal.theta1_rad) > FALL_LEAN_RAD or abs(state.frontal.theta1_rad) > FALL_LEAN_RAD:
            self._fallen = True
            return self._holding("the robot leans beyond recovery", start, ControllerMode.FALLEN, state)
        if self._plan is None or self._ticks_since_plan >= self.mpc_every:
            self._plan = self.mpc.solve(state)
            self._plan_state = state
            self._planned_by_tick.clear()
            self._ticks_since_plan = 0
        self._ticks_since_plan += 1
        plan = self._plan
        now = self._ticks_since_plan - 1
        planned = [self._planned_sub_coms(now + ticks) for ticks in (0, 1, 2)]
        # The IK integrates the reference configuration, which the joint impedance holds the robot to. Its
        # sub-CoM targets move with the plan over the tick, plus a slow servo of the measured sub-CoMs onto the
        # plan (it also takes up the impedance's steady sag).
        gain = self.tracking_gain_1_s * self.tick_s
        reference_lower, reference_upper = robot.sub_coms(self._configuration_ref)
        lower = reference_lower + (planned[1][0] - planned[0][0]) + gain * (planned[0][0] - state.lower_com_m)
        upper = reference_upper + (planned[1][1] - planned[0][1]) + gain * (planned[0][1] - state.upper_com_m)
        result = self.ik.solve(self._configuration_ref, lower, upper)
        if not _finite(result.q_ref, result.v_ref):
            return self._holding("the whole-body IK returned a non-finite reference", start, state=state)
        self._configuration_ref = result.q_ref
        # Feed-forward of the planned motion: the joint accelerations that give the sub-CoMs the plan's
        # accelerations (plus a pull onto the plan), through the inverse dynamics at the measured state.
        h = self.tick_s
        accelerations = [(planned[2][i] - 2 * planned[1][i] + planned[0][i]) / h**2 for i in (0, 1)]
        rates = [(planned[1][i] - planned[0][i]) / h for i in (0, 1)]
        joint_accelerations = self.ik.accelerations(
            q, v, accelerations[0], accelerations[1],
            com_references=(planned[0][0], planned[0][1], rates[0], rates[1]), com_gains=self.com_servo_gains,
        )  # fmt: skip
        feedforward = self.ik.feedforward(q, v, joint_accelerations)
        tau = feedforward.tau_Nm
        if not _finite(tau):
            return self._holding("the feed-forward torques are not finite", start, state=state)
        joint_q_ref, joint_v_ref = result.q_ref[7:].copy(), result.v_ref[6:].copy()
        self._hold_unloaded_feet(q, v, joint_q_ref, joint_v_ref, feedforward.left_share)
        if not _finite(joint_q_ref, joint_v_ref):
            return self._holding("the foot-holding references are not finite", start, state=state)
        self._hold = _Hold(joint_q_ref, joint_v_ref, tau.copy(), result.q_ref.copy())
        mode = ControllerMode.BALANCING
        message = "" if plan.status == PlanStatus.OPTIMAL else f"MPC: {plan.status}"
        return Command(
            self._hold.q_ref, self._hold.v_ref, self._hold.tau_ff,
            ControllerStatus(mode, plan.status, str(result.status.value), message), state, plan,
            self._hold.configuration, time.perf_counter() - start,
        )  # fmt: skip

    # The MPC keeps the CoP this fraction of the sole's length away from the support's edges: a real foot
    # with its CoP at the very edge starts to roll, and its contact chatters.
    cop_margin_fraction = 0.1

    # Bandwidth (1/s) of the servo that pulls the reference's sub-CoMs onto the plan.
    tracking_gain_1_s = 20.0
    # Gains (1/s², 1/s) of the acceleration-level pull of the measured sub-CoMs onto the plan: soft enough to
    # leave the ground contact's own vertical mode (about 20 Hz for TALOS) alone.
    com_servo_gains = (30.0, 10.0)

    def _hold_unloaded_feet(self, q, v, joint_q_ref, joint_v_ref, left_share: float) -> None:
        """Blend the references of a lightly loaded leg towards those that keep its foot at its anchor.

        The joint impedance of a leg pulls the body back towards the IK's reference through the leg's foot. A foot
        that carries little weight cannot pass that pull to the ground by friction and slides (a step, by DESIGN
        §6): in a sideways push the trailing foot unloads while the pelvis runs away from the reference. So a leg
        whose foot carries the share ``s < foot_hold_share`` of the weight (the feed-forward's split) takes the
        weight ``1 - s / foot_hold_share`` of the references that hold its foot where the IK anchored it, given the
        measured base and other joints: one Newton step of the foot's placement error, and the joint velocities
        that keep the foot still. Its impedance then pins the foot, and the loaded leg balances the body.
        Updates ``joint_q_ref``, ``joint_v_ref`` (nv - 6, Pinocchio's joint order) in place.
        """
        if self.foot_hold_share <= 0.0:
            return
        holds = [1.0 - min(share / self.foot_hold_share, 1.0) for share in (left_share, 1.0 - left_share)]
        for foot, hold in enumerate(holds):
            # Below 5 % the blend moves the references by little: spare a robot standing slightly off-centre the
            # leg solves.
            if hold > 0.05:
                held = self.ik.foot_hold(q, v, foot)
                positions, velocities = held.position_indices, held.velocity_indices
                joint_q_ref[positions] += hold * (held.positions - joint_q_ref[positions])
                joint_v_ref[velocities] += hold * (held.velocities - joint_v_ref[velocities])

    def _planned_sub_coms(self, ticks: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper CoMs (m) the current plan puts ``ticks`` ticks after it was made.

        Each tick needs them at itself and at the next two ticks: the two it shares with the previous one are
        kept until the next plan. They are placed from the rod lengths and ankle points of the state the plan
        started from, which hardly change over a re-planning period.
        """
        planned = self._planned_by_tick.get(ticks)
        if planned is None:
            after_s = ticks * self.tick_s
            references = {}
            for plane in PLANES:
                q_ref, dq_ref = self._plan.planes[plane].reference(after_s)
                references[plane] = self._plan_state.plane(plane).with_coordinates(q_ref, dq_ref)
            # The masses' positions are planned in the sagittal plane (see plane_strategies): take its heights.
            planned = self.robot.sub_coms_from_pendulum(
                references["sagittal"], references["frontal"], height_from="sagittal"
            )
            self._planned_by_tick[ticks] = planned
        return planned

    def _holding(self, message, start, mode=ControllerMode.HOLDING, state=None) -> Command:
        """The last safe command, with zero velocity references."""
        hold = self._hold
        return Command(
            hold.q_ref, np.zeros_like(hold.v_ref), hold.tau_ff, ControllerStatus(mode, message=message), state,
            self._plan, hold.configuration, time.perf_counter() - start,
        )  # fmt: skip
