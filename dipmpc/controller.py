"""The robot-loop balance controller: state → pendulum → plan → whole-body layer → command.

Each :meth:`BalanceController.step` maps the measured state onto the pendulum, re-plans with the MPC every few
ticks, turns the plan's reference for the next tick into sub-CoM targets and realises them on the robot, in one of
two actuation modes:

- ``"torque"`` (robots whose joints take torques): the whole-body inverse-dynamics QP
  (:class:`~dipmpc.wholebody.InverseDynamics`) computes the joint torques that give the sub-CoMs the plan's
  accelerations within friction, each sole's centre of pressure and the torque limits; the robot gets those torques
  with a light joint damping about the velocity they lead to. An observer of the external force
  (:class:`~dipmpc.wholebody.ExternalWrenchObserver`) tells the MPC and the QP of a push as it acts;
- ``"position"``: one whole-body IK step (:class:`~dipmpc.wholebody.WholeBodyIK`) moves a reference configuration
  along the plan, and the robot's joint impedance ``τ = τ_ff + kp (q_ref - q) + kd (v_ref - q̇)`` follows it, with
  the feed-forward torques of the planned motion.

The strategies: ``ankle``, ``hip`` and ``full`` are the MPC's (:mod:`dipmpc.mpc`); ``com`` is the torque QP with the
MPC off, holding the standing CoM with the trunk upright, as a stock task-space inverse-dynamics controller would;
``pd`` holds the standing posture with the joint impedance alone. A tick never returns NaN and never raises on a bad
numeric state: it holds a safe command and says so in the status.
"""

from __future__ import annotations

import functools
import math
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numba import literal_unroll

from .humanoid import Humanoid
from .jit import njit
from .mapping import PendulumState, planar_sub_coms
from .mpc import PLANES, BalanceMPC, ObservedPush, Plan, PlanStatus
from .planning import PLANNING, BackgroundPlanner, InlinePlanner, PlanCodec, PlannerStopped, pack_plan, unpack_plan
from .records import builder
from .wholebody import (
    DynamicsStatus,
    DynamicsTargets,
    ExternalWrenchObserver,
    InverseDynamics,
    SoleContacts,
    WholeBodyIK,
)
from .wholebody.dynamics import GRAVITY_M_S2

STRATEGIES = ("pd", "com", "ankle", "hip", "full")
# The strategies the MPC plans for; ``com`` and ``pd`` have no plan.
MPC_STRATEGIES = ("ankle", "hip", "full")
ACTUATIONS = ("torque", "position")
# Default joint impedance: stiffness of 10 N m/rad per N m of effort limit, damping 0.05 s of that.
DEFAULT_STIFFNESS_PER_EFFORT = 10.0
DEFAULT_DAMPING_TIME_S = 0.05
# Torque mode's joint damping about the velocity the torques lead to, per N m of effort limit (N m s/rad): light,
# against the rotor inertias and joint friction the model does not know.
DEFAULT_TORQUE_DAMPING_PER_EFFORT = 0.01
# Beyond these the robot is considered fallen: the controller stops balancing and holds still.
FALL_LEAN_RAD = 0.6


class ControllerMode:
    BALANCING = "balancing"  # mapping, MPC and IK ran
    STANDING = "standing"  # the pd baseline: holding the standing posture
    HOLDING = "holding"  # a step failed or its input was not finite: the last safe command is held
    FALLEN = "fallen"  # the pendulum leans beyond recovery: holding, no more balancing


@dataclass(frozen=True)
class ControllerStatus:
    """What a tick did: ``mode`` (see :class:`ControllerMode`), the MPC's and the whole-body layer's statuses (the IK's
    in position mode, the inverse dynamics' in torque mode), and why."""

    mode: str
    mpc: str | None = None
    ik: str | None = None
    message: str = ""
    dynamics: str | None = None

    @property
    def ok(self) -> bool:
        return self.mode in (ControllerMode.BALANCING, ControllerMode.STANDING)


@dataclass(frozen=True)
class Command:
    """What the robot's joints get, per actuated joint in Pinocchio's order.

    The joint controller applies ``τ = tau_ff + kp (q_ref - q) + kd (v_ref - q̇)`` with the controller's gains
    (:attr:`BalanceController.stiffness_nm_rad`, :attr:`BalanceController.damping_nms_rad`): in position mode a stiff
    impedance about the IK's reference, in torque mode no stiffness and a light damping about the velocity the QP's
    torques lead to, so that ``tau_ff`` is the command.

    Attributes:
        q_ref: Joint positions (nv - 6; rad or m).
        v_ref: Joint velocities (nv - 6; rad/s or m/s).
        tau_ff: Feed-forward torques (nv - 6; N m or N): gravity and contact in position mode, the whole command in
            torque mode.
        status: What this tick did.
        pendulum: The measured pendulum state (``None`` if it could not be computed); see the property.
        plan: The current MPC plan (``None`` for ``pd``, ``com`` or before the first plan).
        configuration_ref: The whole reference configuration (nq) the IK reached, base included.
        compute_time_s: Wall time of the tick.
        external_force_n: The external force on the body the observer estimates (3, N, world axes; zero when none is
            seen or in position mode), ``external_height_m`` the height of its line of action above the CoM, and
            ``observer_bandwidth_hz`` the cut-off of the observer's filter (0 without one: position mode, ``pd``).
        plan_age_s: How long ago (s) the measured state that :attr:`plan` was made from was, at this tick: from 0
            to ``(mpc_every - 1)`` ticks planning inline, ``plan_latency_ticks`` more in the background.
    """

    q_ref: np.ndarray
    v_ref: np.ndarray
    tau_ff: np.ndarray
    status: ControllerStatus
    # A PendulumState, or a function that computes it from the tick's measured state when first asked for.
    measured_pendulum: PendulumState | Callable[[], PendulumState] | None = field(default=None, repr=False)
    plan: Plan | None = None
    configuration_ref: np.ndarray | None = None
    compute_time_s: float = 0.0
    external_force_n: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    external_height_m: float = 0.0
    observer_bandwidth_hz: float = 0.0
    plan_age_s: float = 0.0

    @property
    def pendulum(self) -> PendulumState | None:
        """The measured pendulum state of the tick (``None`` if it could not be computed).

        The MPC needs it on the ticks it plans; on the others the controller does without, and it is computed
        from the tick's measured ``q, v`` when first read (~30 µs), so that a loop that does not read it does not
        pay for it.
        """
        state = self.measured_pendulum
        if callable(state):
            state = state()
            object.__setattr__(self, "measured_pendulum", state)  # computed once: the command stays as it was
        return state


# Every torque tick makes one, with all its fields.
_command = builder(Command)


@functools.cache
def _balancing_status(plan_status: str | None, ik_status, dynamics_status=None) -> ControllerStatus:
    """The status of a tick that balanced (one object per set of statuses: a tick need not build it)."""
    message = "" if plan_status in (None, PlanStatus.OPTIMAL) else f"MPC: {plan_status}"
    if dynamics_status is DynamicsStatus.RELAXED:
        message = (message + "; " if message else "") + "inverse dynamics: joint limits relaxed"
    return ControllerStatus(
        ControllerMode.BALANCING, plan_status, None if ik_status is None else str(ik_status.value), message,
        None if dynamics_status is None else str(dynamics_status.value),
    )  # fmt: skip


# No joint angle, velocity or torque of a robot, nor a base position in metres, comes near this: a number beyond it
# is a solve gone wrong, and MuJoCo stops a simulation whose controls pass 1e10.
_ABSURD = 1e9


@njit
def _finite(*vectors: np.ndarray) -> bool:
    """Whether every entry of the 1-D arrays ``vectors`` is finite and of a size a robot can mean (their sum of squares
    is NaN or infinite when any entry is, and beyond ``_ABSURD²`` when one is absurd). Compiled: 0.5 µs for three
    vectors, against 1.3 µs each for a NumPy dot product and 5 for ``np.isfinite``."""
    total = 0.0
    for vector in literal_unroll(vectors):
        for value in vector:
            total += value * value
    return total <= _ABSURD * _ABSURD


@dataclass
class _Hold:
    q_ref: np.ndarray
    v_ref: np.ndarray
    tau_ff: np.ndarray
    configuration: np.ndarray = field(default=None)


@dataclass
class _Planned:
    """A plan and what the ticks that use it take from it, indexed by the ticks since the state it was made from
    (see :meth:`BalanceController._make_plan`)."""

    plan: Plan
    sub_coms: tuple[np.ndarray, ...]  # positions, steps, rates, accelerations (see _planned_sub_coms)
    trunk: tuple | None = None  # torque mode: the upper rod's motion (see _planned_trunk_motion)
    reference_motion: tuple[np.ndarray, np.ndarray] | None = None  # torque mode: the posture's start and rates
    configuration_ref: np.ndarray | None = None  # torque mode: the IK's reference configuration after its step
    pendulum: PendulumState | None = None  # the state planned from (planning inline: the tick may report it)


class _PlanCodec(PlanCodec):
    """How the controller's plan requests and answers cross to and from its background planner
    (:mod:`dipmpc.planning`): a request is the measured ``q, v`` and the observed push; an answer a :class:`_Planned`
    without what both processes hold (the MPC's problems, the pendulum state)."""

    def __init__(self, controller: "BalanceController"):
        model = controller.robot.model
        self._nq, self._nv = model.nq, model.nv
        self.request_size = 6 + model.nq + model.nv
        self._mpcs = controller.mpc.mpcs

    def write_request(self, arguments, floats) -> None:
        q, v, push, _ = arguments  # the pendulum: the worker maps it itself
        floats[0] = push is not None
        if push is not None:
            floats[1:4], floats[4], floats[5] = push
        floats[6:6 + self._nq] = q
        floats[6 + self._nq:] = v

    def read_request(self, floats) -> tuple:
        push = (floats[1:4].copy(), float(floats[4]), float(floats[5])) if floats[0] else None
        return floats[6:6 + self._nq].copy(), floats[6 + self._nq:].copy(), push, None

    def pack(self, planned: _Planned, arrays) -> tuple:
        put = arrays.put
        reference = None
        if planned.reference_motion is not None:
            reference = (put(planned.reference_motion[0]), put(planned.reference_motion[1]),
                         put(planned.configuration_ref))  # fmt: skip
        return (pack_plan(planned.plan, self._mpcs, arrays), tuple(put(a) for a in planned.sub_coms),
                None if planned.trunk is None else put(planned.trunk), reference)  # fmt: skip

    def unpack(self, packed: tuple, arrays) -> _Planned:
        plan, sub_coms, trunk, reference = packed
        get = arrays.get
        if trunk is not None:
            trunk = tuple(tuple(motion) for motion in get(trunk).tolist())
        planned = _Planned(unpack_plan(plan, self._mpcs, Plan, arrays), tuple(get(i) for i in sub_coms), trunk)
        if reference is not None:
            planned.reference_motion = (get(reference[0]), get(reference[1]))
            planned.configuration_ref = get(reference[2])
        return planned


# The controller configurations whose planning kernels this process has loaded (see _load_planning_kernels).
_PLANNING_KERNELS_LOADED: set = set()


def _load_planning_kernels(arguments: dict, torque_mode: bool) -> None:
    """Make one plan with a throwaway inline controller of the same configuration, once per process and kind of
    configuration: the compiled kernels a plan runs are loaded from their cache (or compiled) here, before the
    fork, and not by every worker in its first plan, which may then take seconds."""
    key = (arguments["strategy"], bool(arguments["arms_tied"]), torque_mode, repr(arguments["mpc_options"]),
           repr(arguments["ik_options"]))  # fmt: skip
    if key in _PLANNING_KERNELS_LOADED:
        return
    robot = arguments["robot"]
    throwaway = BalanceController(**{**arguments, "planning": "inline", "plan_latency_ticks": None})
    standing, still = robot.q_standing, np.zeros(robot.model.nv)
    throwaway._make_plan(standing, still, None)
    if torque_mode:  # a push takes more of the MPC's rows
        throwaway._make_plan(standing, still, (np.array([10.0, 5.0, 0.0]), 0.3, throwaway.lasting_after_s + 0.1))
    _PLANNING_KERNELS_LOADED.add(key)


def default_planning(actuation: str, strategy: str) -> str:
    """``"background"`` for an MPC strategy in torque actuation, where plans taken 3 ticks late keep every J_max of
    the push table within 1 N·s of inline planning's, else ``"inline"``: in position actuation the same latency
    cost up to 3 N·s sideways (the joint impedance follows the plan's references, and older ones pull the body
    further from where it is). ``"inline"`` too where the platform cannot fork."""
    background = actuation == "torque" and strategy in MPC_STRATEGIES and hasattr(os, "fork")
    return "background" if background else "inline"


def default_actuation(robot: Humanoid) -> str:
    """``"torque"`` for a robot whose every joint that carries mass has a torque limit in its URDF (its joints take
    torques, as TALOS's and G1's do in MuJoCo), else ``"position"``.

    Joints that move only massless links (the fingers of a hand whose URDF gives them no inertia and no effort, as
    Romeo's) do not count: no torque of theirs enters the balance, and the torque QP gives them none.
    """
    model = robot.model
    data = model.createData()
    pin.computeSubtreeMasses(model, data)
    for joint in range(1, model.njoints):
        start, count = model.idx_vs[joint], model.nvs[joint]
        if start < 6:  # the floating base
            continue
        effort = model.effortLimit[start : start + count]
        if data.mass[joint] > 0.0 and not bool(np.all(np.isfinite(effort) & (effort > 0.0))):
            return "position"
    return "torque"


class BalanceController:
    """Balance a humanoid with the reconfigurable-pendulum MPC.

    Args:
        robot: The humanoid.
        strategy: ``"full"`` (leans and mass shifts), ``"hip"`` (leans), ``"ankle"`` (one lean), ``"com"`` (torque
            mode only: the whole-body QP holding the standing CoM, no MPC), or ``"pd"`` (the naive baseline: the
            joint impedance holding the standing posture, no balance control).
        arms_tied: Lock the arm joints to the trunk (the paper's second condition).
        tick_s: Control period (s).
        mpc_every: Re-plan every this many ticks (the MPC's 10 ms at a 1 kHz tick by default).
        actuation: ``"torque"`` (the whole-body inverse dynamics) or ``"position"`` (IK and joint impedance); by
            default :func:`default_actuation`. ``pd`` is the same joint impedance in both.
        stiffness_nm_rad, damping_nms_rad: Joint gains (nv - 6) the robot's joint controller (or
            :meth:`dipmpc.sim.Simulation.set_joint_gains`) applies: by default proportional to each joint's effort
            limit, stiff in position mode and for ``pd``, a light damping alone in torque mode.
        mpc_options: Passed to :meth:`BalanceMPC.for_robot` (``horizon_s``, ``dt_s``, ``weights``, ...).
        ik_options: Passed to :class:`WholeBodyIK`.
        dynamics_options: Passed to :class:`~dipmpc.wholebody.InverseDynamics` (``weights``, gains, ...).
        friction_coefficient: The controller's own friction coefficient μ (the ground's is never known): the torque QP
            keeps every sole corner's force inside its friction pyramid, and the MPC its ground reaction within it.
        foot_hold_share: Position mode: a foot carrying less than this share of the weight (0 to 0.5) gives its leg
            over, in proportion, from balancing the body to holding the foot in place
            (:meth:`WholeBodyIK.foot_hold`); 0 turns that off.
        observer_options: Torque mode: passed to :class:`~dipmpc.wholebody.ExternalWrenchObserver`
            (``bandwidth_hz``, ``threshold_n``).
        planning: Where the MPC runs (:mod:`dipmpc.planning`): ``"inline"``, within the tick that asks for a plan
            (every ``mpc_every``-th tick then takes several times the others), or ``"background"``, in a worker
            process forked from this one, the plan taken ``plan_latency_ticks`` ticks after its request and used
            shifted to its age; by default :func:`default_planning` (background in torque actuation). Call
            :meth:`close` (or use the controller as a context manager) to end the worker before the controller is
            garbage-collected.
        plan_latency_ticks: Background planning: how many ticks (1 to ``mpc_every``) after the state it is made from a
            plan is taken; the tick then waits for it if the worker is late. Default: :attr:`default_plan_latency_ticks`
            (3 ticks, at most ``mpc_every``).
    """

    def __init__(
        self,
        robot: Humanoid,
        strategy: str = "full",
        arms_tied: bool = False,
        tick_s: float = 1e-3,
        mpc_every: int = 10,
        actuation: str | None = None,
        stiffness_nm_rad: np.ndarray | None = None,
        damping_nms_rad: np.ndarray | None = None,
        mpc_options: dict | None = None,
        ik_options: dict | None = None,
        dynamics_options: dict | None = None,
        friction_coefficient: float = 0.7,
        foot_hold_share: float = 0.5,
        observer_options: dict | None = None,
        planning: str | None = None,
        plan_latency_ticks: int | None = None,
    ):
        arguments = {name: value for name, value in locals().items() if name != "self"}
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
        actuation = default_actuation(robot) if actuation is None else actuation
        if actuation not in ACTUATIONS:
            raise ValueError(f"unknown actuation {actuation!r}: use one of {', '.join(ACTUATIONS)}")
        if strategy == "com" and actuation != "torque":
            raise ValueError("strategy 'com' is the torque-level whole-body QP: use it with actuation='torque'")
        if not (math.isfinite(tick_s) and tick_s > 0):
            raise ValueError(f"tick_s must be a positive duration in seconds, got {tick_s!r}")
        if not (math.isfinite(foot_hold_share) and 0.0 <= foot_hold_share <= 0.5):
            raise ValueError(f"foot_hold_share must be a share of the weight in [0, 0.5], got {foot_hold_share!r}")
        if int(mpc_every) < 1:
            raise ValueError(f"mpc_every must be a positive number of ticks, got {mpc_every!r}")
        if planning is None:
            planning = default_planning(actuation, strategy)
        if planning not in PLANNING:
            raise ValueError(f"unknown planning {planning!r}: use one of {', '.join(PLANNING)}")
        if planning == "inline":
            if plan_latency_ticks not in (None, 0):
                raise ValueError("plan_latency_ticks is for planning='background': inline plans are used at once")
            plan_latency_ticks = 0
        elif plan_latency_ticks is None:
            plan_latency_ticks = min(self.default_plan_latency_ticks, int(mpc_every))
        elif not 1 <= int(plan_latency_ticks) <= int(mpc_every):
            raise ValueError(f"plan_latency_ticks must be 1 to mpc_every ({int(mpc_every)}) ticks for background "
                             f"planning, got {plan_latency_ticks!r}")  # fmt: skip
        self.robot = robot
        self.strategy = strategy
        self.arms_tied = bool(arms_tied)
        self.tick_s = float(tick_s)
        self.mpc_every = int(mpc_every)
        self.actuation = actuation
        self.foot_hold_share = float(foot_hold_share)
        self.planning = planning
        self.plan_latency_ticks = int(plan_latency_ticks)
        model = robot.model
        effort = model.effortLimit[6:]
        torque_mode = self.torque_mode = actuation == "torque" and strategy != "pd"
        if stiffness_nm_rad is None:
            stiffness_nm_rad = np.zeros(model.nv - 6) if torque_mode else DEFAULT_STIFFNESS_PER_EFFORT * effort
        self.stiffness_nm_rad = np.asarray(stiffness_nm_rad, dtype=float)
        if damping_nms_rad is None:
            damping_nms_rad = (DEFAULT_TORQUE_DAMPING_PER_EFFORT * effort if torque_mode
                               else DEFAULT_DAMPING_TIME_S * DEFAULT_STIFFNESS_PER_EFFORT * effort)  # fmt: skip
        self.damping_nms_rad = np.asarray(damping_nms_rad, dtype=float)
        for name, gains in (("stiffness_nm_rad", self.stiffness_nm_rad), ("damping_nms_rad", self.damping_nms_rad)):
            if gains.shape != (model.nv - 6,):
                raise ValueError(f"{name} must have shape ({model.nv - 6},) for {robot.name}, got {gains.shape}")
        # In torque mode the IK only gives the posture task its reference motion: it steps once per plan, over the
        # plan's period, and the posture's target moves along that step tick by tick.
        reference_step_s = self.tick_s * (self.mpc_every if torque_mode else 1)
        self.ik = WholeBodyIK(robot, arms_tied=self.arms_tied, dt_s=reference_step_s, **(ik_options or {}))
        self.contacts = SoleContacts.for_robot(robot, friction_coefficient, cop_margin_m=self.sole_cop_margin_m)
        if torque_mode:
            # The torque QP holds the soles' CoPs inside their rectangles itself: the plan keeps a smaller margin.
            # The plan's ground reaction keeps within the friction the QP's pyramids allow along each axis.
            defaults = {"cop_margin_m": self.torque_cop_margin_m,
                        "friction_coefficient": self.contacts.axis_friction_coefficient}
        else:
            defaults = {"cop_margin_m": self.cop_margin_fraction * (robot.config.sole_x_m[1] - robot.config.sole_x_m[0])}
        mpc_options = {**defaults, **(mpc_options or {})}
        self.mpc = BalanceMPC.for_robot(robot, strategy, **mpc_options) if strategy in MPC_STRATEGIES else None
        self._standing_tau = self.ik.feedforward(robot.q_standing).tau_Nm.copy()
        self.dynamics = self.observer = None
        if torque_mode:
            self.dynamics = InverseDynamics(robot, self.contacts, arms_tied=self.arms_tied, tick_s=self.tick_s,
                                            **(dynamics_options or {}))  # fmt: skip
            self.observer = ExternalWrenchObserver(robot.total_mass_kg, self.tick_s, **(observer_options or {}))
            standing = robot.pendulum_state(robot.q_standing)
            self._standing_com = standing.com_m.copy()
            self._com_target = self._standing_com.copy()
            # How far (m) the whole CoM may lean from standing: along x inside the support with a margin, along y
            # part of the way to either sole's centre.
            corners = robot.support_polygon(robot.q_standing)
            soles = robot.sole_placements(robot.q_standing)
            forward = 1.0 - self.lean_margin_share
            sideways = sorted(self.lateral_lean_share * (sole.translation[1] - self._standing_com[1]) for sole in soles)
            self._lean_range_m = (
                (forward * (corners[:, 0].min() - self._standing_com[0]),
                 forward * (corners[:, 0].max() - self._standing_com[0])),
                (sideways[0], sideways[1]),
            )  # fmt: skip
            # The standing CoM's height (m) above the soles, to put the observed push's height above the ground.
            self._standing_com_height_m = float(self._standing_com[2] - np.mean([s.translation[2] for s in soles]))
            self._standing_upper_leans = (standing.sagittal.theta2_rad, standing.frontal.theta2_rad)
            # The tick's targets, written in place by one compiled call (_plan_tick_targets): the QP reads them at
            # once, within the tick.
            self._tick_targets = (np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.zeros(robot.model.nv - 6))
            self._rod_inertias = tuple(
                (robot.pendulum_parameters[plane].inertia1_kgm2, robot.pendulum_parameters[plane].inertia2_kgm2)
                for plane in PLANES
            )  # fmt: skip
        self._planner = None
        if self.mpc is not None:
            # The QP's first solve from nothing would be the first tick's, five times a later plan's.
            self.mpc.warm_up(robot.pendulum_state(robot.q_standing))
            # The times after the state a plan starts from (s) of the ticks that use it, for its sub-CoM targets:
            # the references hold the first interval's accelerations up to its end.
            first_interval_s = min(mpc.problem.dt_s for mpc in self.mpc.mpcs.values())
            ticks = self.mpc_every + self.plan_latency_ticks + 2
            self._plan_times_s = np.minimum(np.arange(ticks) * self.tick_s, first_interval_s)
            self._last_plan_tick = ticks - 3  # the last tick the accelerations reach
        self.reset()
        if self.mpc is not None:
            if planning == "inline":
                self._planner = InlinePlanner(self._make_plan)
            else:
                _load_planning_kernels(arguments, self.torque_mode)
                # Forked last, once everything the worker plans with is built.
                self._planner = BackgroundPlanner(self._make_plan, self._reset_reference, _PlanCodec(self),
                                                  self.plan_latency_ticks, self._warm_up_worker)  # fmt: skip

    def _warm_up_worker(self) -> None:
        """Run by a new background worker before its first plan. A forked worker shares this process's memory
        until it writes to it, and each page's first write then costs a copy: its first plans took 4–12 ms instead
        of 1–2 (TALOS). Warming its MPC up writes the MPC's pages once and leaves it as it was."""
        self.mpc.warm_up(self.robot.pendulum_state(self.robot.q_standing))

    def close(self) -> None:
        """End the background planner's worker process (nothing to do planning inline). The controller then plans
        inline, from its next tick's state."""
        if isinstance(self._planner, BackgroundPlanner):
            self._plan_inline()

    def _plan_inline(self) -> None:
        self._planner.close()
        self._planner = InlinePlanner(self._make_plan)
        self.planning, self.plan_latency_ticks = "inline", 0
        self._waiting, self._ticks_since_request = False, self.mpc_every

    def __enter__(self) -> "BalanceController":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def reset(self, q: np.ndarray | None = None) -> None:
        """Start over from configuration ``q`` (the standing posture by default)."""
        robot = self.robot
        q = robot.q_standing.copy() if q is None else np.array(q, dtype=float)
        self._reset_reference(q)
        self._plan: Plan | None = None
        self._planned: _Planned | None = None
        self._ticks_since_plan = 0
        self._ticks_since_request = self.mpc_every  # the first tick asks for a plan
        self._waiting = False
        if self._planner is not None:
            self._planner.reset(q)
        self._tick = 0
        self._fallen = False
        self._hold = _Hold(robot.q_standing[7:].copy(), np.zeros(robot.model.nv - 6), self._standing_tau.copy(),
                           robot.q_standing.copy())  # fmt: skip
        if self.dynamics is not None:
            self.dynamics.reset(robot.q_standing)
            self.observer.reset()

    def step(self, q: np.ndarray, v: np.ndarray) -> Command:
        """One control tick from the measured configuration ``q`` (nq) and velocity ``v`` (nv)."""
        start = time.perf_counter()
        model = self.robot.model
        # Contiguous: the compiled checks below are made for such arrays (another layout would compile anew).
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        if q.shape != (model.nq,) or v.shape != (model.nv,):
            raise ValueError(f"q and v must have shapes ({model.nq},) and ({model.nv},), got {q.shape} and {v.shape}")
        self._tick += 1
        if not _finite(q, v):
            return self._holding("the measured state is not finite (or beyond 1e9)", start)
        if self.strategy == "pd":
            return Command(self._hold.q_ref, self._hold.v_ref, self._hold.tau_ff,
                           ControllerStatus(ControllerMode.STANDING), configuration_ref=self._hold.configuration,
                           compute_time_s=time.perf_counter() - start)  # fmt: skip
        try:
            if self.torque_mode:
                return self._balance_torque(q, v, start)
            return self._balance(q, v, start)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as error:
            return self._holding(f"the tick failed: {error}", start, q=q, v=v)

    def _balance(self, q: np.ndarray, v: np.ndarray, start: float) -> Command:
        robot = self.robot
        # The tick needs rod 1's leans and the sub-CoMs, which the kinematics the feed-forward shares hold: rod 1
        # points from the ankle point to the lower CoM (see dipmpc.mapping). The planner maps the whole pendulum.
        measured = self.ik.shared_kinematics(q)
        sub_coms = measured.sub_coms
        rod = measured.lower_com - measured.ankle_point
        leans = math.atan2(rod[0], rod[2]), math.atan2(rod[1], rod[2])
        state = functools.partial(robot.pendulum_state, q.copy(), v.copy())
        if self._fallen or abs(leans[0]) > FALL_LEAN_RAD or abs(leans[1]) > FALL_LEAN_RAD:
            self._fallen = True
            return self._holding("the robot leans beyond recovery", start, ControllerMode.FALLEN, state)
        if self._advance_plan(q, v) and self._planned.pendulum is not None:
            state = self._planned.pendulum
        # A plan that failed leaves the last one in use a little longer: its references end where they were planned.
        now = min(self._ticks_since_plan, self._last_plan_tick)
        self._ticks_since_plan += 1
        plan = self._plan
        positions, _, step_rates, accelerations = self._planned.sub_coms
        planned, rate, acceleration = positions[now], step_rates[now], accelerations[now]
        # The IK integrates the reference configuration, which the joint impedance holds the robot to. Its
        # sub-CoMs move with the plan over the tick, plus a slow servo of the measured sub-CoMs onto the plan (it
        # also takes up the impedance's steady sag); the IK is given that motion as velocities over the tick.
        velocities = step_rates[now] + self.tracking_gain_1_s * (planned - sub_coms)
        result = self.ik.solve(self._configuration_ref, None, None, velocities[0], velocities[1])
        # Feed-forward of the planned motion: the joint accelerations that give the sub-CoMs the plan's
        # accelerations (plus a pull onto the plan), through the inverse dynamics at the measured state.
        joint_accelerations = self.ik.accelerations(
            q, v, acceleration[0], acceleration[1],
            com_references=(planned[0], planned[1], rate[0], rate[1]), com_gains=self.com_servo_gains,
        )  # fmt: skip
        feedforward = self.ik.feedforward(q, v, joint_accelerations)
        tau = feedforward.tau_Nm
        joint_q_ref, joint_v_ref = result.q_ref[7:].copy(), result.v_ref[6:].copy()
        self._hold_unloaded_feet(q, v, joint_q_ref, joint_v_ref, feedforward.left_share)
        # One check of everything commanded (numbers in, numbers out: a NaN anywhere reaches these); which part
        # failed is looked for only when one did.
        if not _finite(result.q_ref, result.v_ref, tau, joint_q_ref, joint_v_ref):
            return self._holding(self._non_finite_part(result, tau), start, state=state)
        self._configuration_ref = result.q_ref
        self._hold = _Hold(joint_q_ref, joint_v_ref, tau, result.q_ref.copy())
        return Command(
            self._hold.q_ref, self._hold.v_ref, self._hold.tau_ff, _balancing_status(plan.status, result.status), state,
            plan, self._hold.configuration, time.perf_counter() - start, plan_age_s=now * self.tick_s,
        )  # fmt: skip

    def _balance_torque(self, q: np.ndarray, v: np.ndarray, start: float) -> Command:
        """One torque-mode tick: the state in one pass, the pendulum and its plan, the whole-body QP, the command."""
        robot, observer = self.robot, self.observer
        state = self.dynamics.update(q, v)
        pushing = observer.update(state)
        # Rod 1 points from the ankle point to the lower CoM (see dipmpc.mapping).
        rod = state.lower_com - state.ankle_point
        leans = math.atan2(rod[0], rod[2]), math.atan2(rod[1], rod[2])
        pendulum = functools.partial(robot.pendulum_state, q.copy(), v.copy())
        if self._fallen or abs(leans[0]) > FALL_LEAN_RAD or abs(leans[1]) > FALL_LEAN_RAD:
            self._fallen = True
            return self._holding("the robot leans beyond recovery", start, ControllerMode.FALLEN, pendulum, q, v)
        configuration_ref = None
        plan_age_s = 0.0
        if self.mpc is None:
            targets = self._com_targets(state)
            plan_status = None
        else:
            if self._advance_plan(q, v, pushing, self.dynamics.pendulum_state) and self._planned.pendulum is not None:
                pendulum = self._planned.pendulum
            plan_age_s = self._ticks_since_plan * self.tick_s
            targets, configuration_ref = self._plan_targets(state, pushing)
            plan_status = self._plan.status
        result = self.dynamics.solve(targets)
        if result.status is DynamicsStatus.FAILED:
            observer.lost_track()
            return self._holding("the inverse dynamics found no solution", start, state=pendulum, q=q, v=v)
        observer.commanded(result.contact_momentum_rate)
        tau = result.tau_Nm
        # The damping acts about the velocity the torques lead to over the tick.
        joint_v_ref = v[6:] + self.tick_s * result.accelerations[6:]
        joint_q_ref = robot.q_standing[7:] if configuration_ref is None else configuration_ref[7:]
        if not _finite(tau, joint_v_ref, joint_q_ref):
            observer.lost_track()
            return self._holding("the joint torques are not finite (or beyond 1e9)", start, state=pendulum, q=q, v=v)
        self._hold = _Hold(joint_q_ref.copy(), joint_v_ref, tau, None if configuration_ref is None
                           else configuration_ref.copy())  # fmt: skip
        return _command((
            self._hold.q_ref, joint_v_ref, tau, _balancing_status(plan_status, None, result.status), pendulum,
            self._plan, self._hold.configuration, time.perf_counter() - start,
            observer.force_n.copy() if pushing else np.zeros(3), observer.push_height_above_com_m(),
            observer.bandwidth_hz, plan_age_s,
        ))  # fmt: skip

    def _reset_reference(self, q: np.ndarray) -> None:
        """Start the IK's reference motion over from ``q`` (in the planner's process too)."""
        self.ik.reset(self.robot.q_standing)
        self._configuration_ref = np.array(q, dtype=float)

    def _advance_plan(self, q, v, pushing: bool = False, shared_pendulum: Callable | None = None) -> bool:
        """Ask the planner for a plan every ``mpc_every`` ticks, from this tick's state, and take each
        ``plan_latency_ticks`` after its request (the first at once). Returns whether this tick took one.

        ``shared_pendulum``: computes the tick's pendulum state from a pass already made (torque mode), for the
        inline planner. Should the background planner's worker stop, the controller plans inline from this tick on
        (with a warning).
        """
        try:
            return self._advance_planner(q, v, pushing, shared_pendulum)
        except PlannerStopped as stopped:
            warnings.warn(f"{stopped}: the controller plans inline from now on", RuntimeWarning, stacklevel=3)
            self._plan_inline()
            return self._advance_planner(q, v, pushing, shared_pendulum)

    def _advance_planner(self, q, v, pushing, shared_pendulum) -> bool:
        planner = self._planner
        since = self._ticks_since_request
        self._ticks_since_request += 1  # counted first: a plan that fails is asked for again in time
        took = False
        if self._waiting and since >= planner.latency_ticks:
            self._take_plan(since)
            took = True
        if since >= self.mpc_every or self._planned is None:
            push = self._observed_push() if pushing else None
            inline = isinstance(planner, InlinePlanner)
            planner.request(q, v, push, shared_pendulum() if inline and shared_pendulum is not None else None)
            self._ticks_since_request, self._waiting = 1, True
            if self._planned is None or planner.latency_ticks == 0:
                self._take_plan(0)
                took = True
        return took

    def _take_plan(self, age_ticks: int) -> None:
        self._waiting = False
        planned = self._planner.collect()
        self._planned, self._plan = planned, planned.plan
        self._ticks_since_plan = age_ticks

    def _make_plan(self, q, v, push, pendulum: PendulumState | None = None) -> _Planned:
        """A plan from the measured ``q, v`` (and the pendulum state they map to, when the tick has it), knowing of
        the observed push ``push`` (:meth:`_observed_push`, ``None`` when there is none), and what the ticks that
        use it need: the sub-CoMs it puts at each of them, in torque mode also the trunk's motion and the IK's
        reference step. Runs in the planner's process."""
        if pendulum is None:
            pendulum = self.robot.pendulum_state(q, v)
        plan = self.mpc.solve(pendulum, None if push is None else self._observed_pushes(pendulum, *push))
        planned = _Planned(plan, self._planned_sub_coms(plan, pendulum), pendulum=pendulum)
        if self.torque_mode:
            planned.trunk = self._planned_trunk_motion(plan)
            # The reference motion: the IK moves the reference configuration with the plan (as in position mode),
            # one step over the plan's period.
            positions, _, step_rates, _ = planned.sub_coms
            measured = np.array([pendulum.lower_com_m, pendulum.upper_com_m])
            velocities = step_rates[0] + self.tracking_gain_1_s * (positions[0] - measured)
            start = self._configuration_ref
            reference = self.ik.solve(start, None, None, velocities[0], velocities[1])
            planned.reference_motion = (start[7:].copy(), reference.v_ref[6:].copy())
            planned.configuration_ref = self._configuration_ref = reference.q_ref
        return planned

    def _com_targets(self, state) -> DynamicsTargets:
        """``com``: the whole CoM pulled onto the standing one, the trunk upright, the standing posture."""
        stiffness, damping = self.com_gains
        acceleration = stiffness * (self._standing_com - state.com) - damping * state.com_velocity
        return DynamicsTargets(com_acceleration=acceleration, **self._external(state))

    def _com_target_now(self) -> np.ndarray:
        """The whole CoM's target (3, m): the standing CoM, or under a push that lasts (seen for longer than
        ``lasting_after_s``) the static lean that balances it, reached over ``lean_in_s``.

        At rest under a horizontal force ``F`` at height ``h`` above the soles, the ground's moment vanishes about a
        CoP under the standing CoM when the CoM sits ``h F / (m g)`` from it against the force. The lean is bounded
        to keep the CoM inside the support (``lean_margin_share``).
        """
        target = self._com_target
        target[:] = self._standing_com
        observer = self.observer
        lasting_s = observer.push_age_s - self.lasting_after_s
        if not observer.pushing or lasting_s <= 0.0:
            return target
        share = min(1.0, lasting_s / self.lean_in_s) if self.lean_in_s > 0.0 else 1.0
        height_m = self._standing_com_height_m + observer.push_height_above_com_m()
        weight_n = self.robot.total_mass_kg * GRAVITY_M_S2
        for axis, (low, high) in enumerate(self._lean_range_m):
            lean = -observer.force_n[axis] * height_m / weight_n
            target[axis] += share * min(max(lean, low), high)
        return target

    def _external(self, state) -> dict:
        """The observed push for the QP's dynamics, as keyword arguments of :class:`DynamicsTargets`."""
        if not self.observer.pushing:
            return {}
        force = self.observer.force_n.copy()
        force[2] = 0.0
        return {"external_force_n": force, "external_point_m": self.observer.push_point_m(state)}

    def _observed_push(self) -> tuple[np.ndarray, float, float]:
        """What the MPC is told of the push the observer sees now: its force (3, N), its height above the CoM (m),
        and how long it has been seen (s)."""
        observer = self.observer
        return observer.force_n.copy(), observer.push_height_above_com_m(), observer.push_age_s

    def _observed_pushes(self, pendulum: PendulumState, force: np.ndarray, height_above_com_m: float,
                         age_s: float) -> dict[str, ObservedPush]:  # fmt: skip
        """The push (:meth:`_observed_push`) per plane, for the MPC: its force along the plane, its height above the
        plane's ankle point, and how much longer it is expected to go on."""
        height_m = pendulum.com_m[2] + height_above_com_m
        if age_s > self.lasting_after_s:
            ahead_s = math.inf  # a push that has outlasted an impulse is held over the whole horizon
        else:
            ahead_s = 0.0 if self.push_duration_s is None else max(0.0, self.push_duration_s - age_s)
        return {
            plane: ObservedPush(float(force[axis]), float(height_m - pendulum.plane(plane).ankle_vertical_m), ahead_s)
            for axis, plane in enumerate(PLANES)
        }  # fmt: skip

    def _plan_targets(self, state, pushing: bool) -> tuple[DynamicsTargets, np.ndarray | None]:
        """The QP's targets at this tick, and the IK's reference configuration (the posture task's).

        The whole CoM is pulled onto the standing one as in ``com``: the QP makes the most of the contacts each tick
        to stop it. The pendulum's shape, the upper CoM relative to the lower one (its hip and its masses), follows
        the plan: the plan's relative acceleration with a pull onto its relative position and velocity. That is what
        the plan knows and a tick does not: how far to fold the hip and move the masses, and when to bring them back.
        The trunk turns with the plan's upper rod, and the posture follows the IK's reference motion.
        """
        # A plan that failed leaves the last one in use a little longer: its references end where they were planned.
        now = min(self._ticks_since_plan, self._last_plan_tick)
        self._ticks_since_plan += 1
        plan, planned = self._plan, self._planned
        positions, _, step_rates, accelerations = planned.sub_coms
        joint_start, joint_rates = planned.reference_motion
        com, relative, trunk_rotation, trunk_rate, posture = self._tick_targets
        (pitch, pitch_rate, pitch_acceleration), (roll, roll_rate, roll_acceleration) = planned.trunk
        _plan_tick_targets(
            positions[now], step_rates[now], accelerations[now], state.lower_com, state.upper_com,
            state.lower_com_velocity, state.upper_com_velocity, state.com, state.com_velocity, self._com_target_now(),
            self.plan_gains[0], self.plan_gains[1], self.com_gains[0], self.com_gains[1], float(self._plan_times_s[now]),
            pitch, pitch_rate, pitch_acceleration, roll, roll_rate, roll_acceleration,
            self.dynamics.trunk_rotation_reference, joint_start, joint_rates, now * self.tick_s,
            com, relative, trunk_rotation, trunk_rate, posture,
        )  # fmt: skip
        momentum = None
        if self.dynamics.weights.momentum > 0.0:
            momentum = self._plan_momentum_rate(state, com, relative, plan)
        targets = DynamicsTargets(
            com_acceleration=com, relative_acceleration=relative, trunk_rotation=trunk_rotation,
            trunk_angular_velocity=trunk_rate, momentum_rate=momentum, posture_q=posture, posture_v=joint_rates,
            **self._external(state),
        )  # fmt: skip
        return targets, planned.configuration_ref

    def _planned_trunk_motion(self, plan: Plan) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The upper rod's lean relative to standing (rad), its rate (rad/s) and acceleration (rad/s²) at the plan's
        start, sagittal then frontal: the trunk turns with them until the next plan (:func:`_plan_tick_targets`)."""
        motion = []
        for plane, standing in zip(PLANES, self._standing_upper_leans):
            planar = plan.planes[plane]
            (q0, dq0), a0 = planar.reference(0.0), planar.first_acceleration
            motion.append((float(q0[1] - standing), float(dq0[1]), float(a0[1])))
        return motion[0], motion[1]

    def _plan_momentum_rate(self, state, com: np.ndarray, relative: np.ndarray, plan: Plan) -> np.ndarray:
        """The centroidal angular momentum's rate the targets imply (3, N m): the two masses' moments about the CoM at
        the sub-CoM accelerations asked for, and the rods' own rotational inertias turning as the plan turns them."""
        robot = self.robot
        total = robot.total_mass_kg
        lower = com - robot.upper_mass_kg / total * relative
        upper = com + robot.lower_mass_kg / total * relative
        rate = (robot.lower_mass_kg * np.cross(state.lower_com - state.com, lower)
                + robot.upper_mass_kg * np.cross(state.upper_com - state.com, upper))  # fmt: skip
        for axis, sign, plane, (inertia1, inertia2) in ((1, 1.0, "sagittal", self._rod_inertias[0]),
                                                        (0, -1.0, "frontal", self._rod_inertias[1])):  # fmt: skip
            accelerations = plan.planes[plane].first_acceleration
            rate[axis] += sign * (inertia1 * accelerations[0] + inertia2 * accelerations[1])
        return rate

    @staticmethod
    def _non_finite_part(result, tau: np.ndarray) -> str:
        if not _finite(result.q_ref, result.v_ref):
            return "the whole-body IK returned a non-finite reference"
        if not _finite(tau):
            return "the feed-forward torques are not finite"
        return "the foot-holding references are not finite"

    # The MPC keeps the CoP this fraction of the sole's length away from the support's edges: a real foot
    # with its CoP at the very edge starts to roll, and its contact chatters.
    cop_margin_fraction = 0.1
    # In torque mode the QP holds each sole's CoP this far (m) inside its rectangle, where the foot does not start to
    # roll, and the plan keeps a little more for its model's errors. Wider margins cost more recovery than the
    # rolling they prevent: 2 mm against 5 raised the sagittal J_max of TALOS, G1, iCub and ARMAR-4 by 0 or 1 N s,
    # and no margin down to none lost one.
    sole_cop_margin_m = 0.002
    torque_cop_margin_m = 0.01

    # Background planning: a plan is taken this many ticks after the state it was made from, 3 ms at 1 kHz, 2.5 times
    # what TALOS's takes on a two-core machine. Later plans cost recovery: in the push table TALOS's forward J_max
    # under `full` was 29 N·s planning inline, 29 with plans 2 ticks late, 28 with 3 and 27 with 5 (the other cells
    # within 1 N·s).
    default_plan_latency_ticks = 3

    # Bandwidth (1/s) of the servo that pulls the reference's sub-CoMs onto the plan.
    tracking_gain_1_s = 20.0
    # Gains (1/s², 1/s) of the acceleration-level pull of the measured sub-CoMs onto the plan: soft enough to
    # leave the ground contact's own vertical mode (about 20 Hz for TALOS) alone.
    com_servo_gains = (30.0, 10.0)
    # Torque mode: the gains (1/s², 1/s) of the sub-CoMs' pull onto the plan, and of the CoM's onto the standing one
    # (``com``), critically damped.
    plan_gains = (100.0, 20.0)
    com_gains = (30.0, 2.0 * math.sqrt(30.0))
    # Torque mode: how long (s) a push the observer sees is expected to last from its start, for the MPC; ``None``:
    # every push is expected to stop now (the plan is redone each period from the push then observed).
    push_duration_s: float | None = 0.1
    # Torque mode: a push seen for longer than this (s) is taken as one that lasts. The MPC then plans with it held
    # over its whole horizon, and the whole CoM's target moves, over ``lean_in_s`` (s), from standing to the static
    # lean that balances the push with the CoP where it stands (:meth:`_com_target_now`), as a person leans into a
    # steady push: the CoP keeps its margin to the support's edge instead of spending it.
    lasting_after_s = 0.2
    lean_in_s = 0.3
    # The lean's target stays this share of the distance from the standing CoM to the support's toe or heel edge
    # away from it. Sideways it goes at most ``lateral_lean_share`` of the way to a sole's centre: by default not at
    # all, for the feet are far apart and leaning the weight onto one of them costs more than it gives (measured
    # under steady pushes: TALOS bears 0.89 of its static limit sideways without the lean, 0.75 with half of it).
    lean_margin_share = 0.2
    lateral_lean_share = 0.0

    def _hold_unloaded_feet(self, q, v, joint_q_ref, joint_v_ref, left_share: float) -> None:
        """Blend the references of a lightly loaded leg towards those that keep its foot at its anchor.

        The joint impedance of a leg pulls the body back towards the IK's reference through the leg's foot. A foot
        that carries little weight cannot pass that pull to the ground by friction and slides (a step, by the
        benchmark's rules, docs/protocol.md): in a sideways push the trailing foot unloads while the pelvis runs away
        from the reference. So a leg whose foot carries the share ``s < foot_hold_share`` of the weight (the
        feed-forward's split) takes the weight ``1 - s / foot_hold_share`` of the references that hold its foot where
        the IK anchored it, given the measured base and other joints: one Newton step of the foot's placement error,
        and the joint velocities that keep the foot still. Its impedance then pins the foot, and the loaded leg
        balances the body.
        Updates ``joint_q_ref``, ``joint_v_ref`` (nv - 6, Pinocchio's joint order) in place.
        """
        # A blend below 5 % moves the references by little: spare a robot standing slightly off-centre the leg
        # solves. Most ticks end at this test.
        if min(left_share, 1.0 - left_share) >= 0.95 * self.foot_hold_share:
            return
        holds = [1.0 - min(share / self.foot_hold_share, 1.0) for share in (left_share, 1.0 - left_share)]
        for foot, hold in enumerate(holds):
            if hold > 0.05:
                held = self.ik.foot_hold(q, v, foot)
                positions, velocities = held.position_indices, held.velocity_indices
                joint_q_ref[positions] += hold * (held.positions - joint_q_ref[positions])
                joint_v_ref[velocities] += hold * (held.velocities - joint_v_ref[velocities])

    def _planned_sub_coms(self, plan: Plan, state: PendulumState) -> tuple[np.ndarray, ...]:
        """The lower and upper CoMs (m) a new plan puts at each tick until the next one, and their motion.

        Returns ``(positions, steps, rates, accelerations)``: the sub-CoMs at ticks ``0 .. mpc_every + 1`` after
        the plan, shape (T, 2, 3) with rows lower, upper; their change over each tick (m), that change over the
        tick (m/s), and their second difference over the tick squared (m/s²), each indexed by the tick it starts
        at. All at once, when the plan is made, rather than one tick at a time. They are placed from the rod
        lengths and ankle points of the state the plan started from, which hardly change over a re-planning
        period; the masses' positions are planned in the sagittal plane (see ``plane_strategies``), so its
        heights are taken.
        """
        planes = [plan.planes[plane] for plane in PLANES]
        states = [state.plane(plane) for plane in PLANES]
        initial, rates = zip(*(planar.reference(0.0) for planar in planes))
        return planned_sub_coms(
            np.array(initial), np.array(rates), np.array([planar.first_acceleration for planar in planes]),
            self._plan_times_s,
            np.array([s.l1_m for s in states]), np.array([s.ankle_horizontal_m for s in states]),
            np.array([s.ankle_vertical_m for s in states]), self.tick_s,
        )  # fmt: skip

    def _holding(self, message, start, mode=ControllerMode.HOLDING, state=None, q=None, v=None) -> Command:
        """A safe command: in position mode the last safe references at rest; in torque mode, with a finite
        measured ``q, v``, gravity compensation plus a damped pull onto the last safe posture (the last safe torques
        at rest otherwise)."""
        hold = self._hold
        tau = hold.tau_ff
        if self.torque_mode and q is not None and _finite(q, v):
            effort = self.robot.model.effortLimit[6:]
            stiffness = DEFAULT_STIFFNESS_PER_EFFORT * effort
            damping = DEFAULT_DAMPING_TIME_S * stiffness
            held = self.ik.feedforward(q).tau_Nm + stiffness * (hold.q_ref - q[7:]) - damping * v[6:]
            if _finite(held):
                tau = held
        return Command(
            hold.q_ref, np.zeros_like(hold.v_ref), tau, ControllerStatus(mode, message=message), state,
            self._plan, hold.configuration, time.perf_counter() - start,
        )  # fmt: skip


# The inverse map of one plane, compiled for planned_sub_coms: one formula, in dipmpc.mapping.
_planar_sub_coms = njit(planar_sub_coms)


@njit
def _plan_tick_targets(
    planned, rate, acceleration, lower, upper, lower_velocity, upper_velocity, com, com_velocity, standing_com,
    plan_stiffness, plan_damping, com_stiffness, com_damping, elapsed_s, pitch0, pitch_rate, pitch_acceleration, roll0,
    roll_rate, roll_acceleration, trunk_reference, joint_start, joint_rates, posture_elapsed_s,
    com_out, relative_out, rotation_out, angular_out, posture_out,
):  # fmt: skip
    """The torque QP's targets at one tick of a plan, in place.

    - ``relative_out``: the upper CoM's acceleration relative to the lower one, the plan's (``acceleration``, 2 x 3,
      at this tick) with a PD pull of the measured relative position and velocity onto the plan's (``planned``,
      ``rate``);
    - ``com_out``: the whole CoM's acceleration, a PD pull onto the standing CoM;
    - ``rotation_out``, ``angular_out``: the trunk's orientation and angular velocity (world axes) ``elapsed_s`` into
      the plan, leaning as the plan's upper rod from its standing orientation ``trunk_reference``: its sagittal lean
      ``pitch0 + pitch_rate t + pitch_acceleration t² / 2`` about y, its frontal one (``roll...``) about -x;
    - ``posture_out``: the joints' reference, ``joint_start + posture_elapsed_s joint_rates``.
    """
    for axis in range(3):
        relative_out[axis] = (
            acceleration[1, axis] - acceleration[0, axis]
            + plan_stiffness * (planned[1, axis] - planned[0, axis] - upper[axis] + lower[axis])
            + plan_damping * (rate[1, axis] - rate[0, axis] - upper_velocity[axis] + lower_velocity[axis])
        )  # fmt: skip
        com_out[axis] = com_stiffness * (standing_com[axis] - com[axis]) - com_damping * com_velocity[axis]
    pitch = pitch0 + (pitch_rate + 0.5 * pitch_acceleration * elapsed_s) * elapsed_s
    roll = -(roll0 + (roll_rate + 0.5 * roll_acceleration * elapsed_s) * elapsed_s)
    cp, sp, cr, sr = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    # R_y(pitch) R_x(roll), then onto the standing orientation.
    turn = np.array([[cp, sp * sr, sp * cr], [0.0, cr, -sr], [-sp, cp * sr, cp * cr]])
    for row in range(3):
        for column in range(3):
            value = 0.0
            for k in range(3):
                value += turn[row, k] * trunk_reference[k, column]
            rotation_out[row, column] = value
    angular_out[0] = -(roll_rate + roll_acceleration * elapsed_s)
    angular_out[1] = pitch_rate + pitch_acceleration * elapsed_s
    angular_out[2] = 0.0
    for joint in range(joint_start.shape[0]):
        posture_out[joint] = joint_start[joint] + posture_elapsed_s * joint_rates[joint]


@njit
def planned_sub_coms(initial, rates, accelerations, after_s, l1_m, ankle_horizontal_m, ankle_vertical_m, tick_s):
    """The lower and upper CoMs a plan puts at several times, and their motion from tick to tick.

    The batched form of :meth:`dipmpc.mpc.PlanarPlan.reference` (constant accelerations over the plan's first
    interval) followed by :func:`dipmpc.mapping.planar_sub_coms`, for a robot loop that wants them at every tick
    until its next plan.

    Args:
        initial, rates, accelerations: The plan's ``(θ1, θ2, d1, d2)``, their rates and accelerations now, one row
            per plane, sagittal then frontal (2 x 4).
        after_s: The times after the plan (T,), within its first interval.
        l1_m, ankle_horizontal_m, ankle_vertical_m: Each plane's rod-1 length and ankle point (2,).
        tick_s: The time between two entries of ``after_s``, for the rates.

    Returns:
        ``(positions (T x 2 x 3), steps (T-1 x 2 x 3), rates (T-1 x 2 x 3), accelerations (T-2 x 2 x 3))``: rows
        lower, upper; x from the sagittal plane, y from the frontal, heights from the sagittal one (the plane in
        which the masses' positions are planned); steps are the changes over each tick (m), rates those over the
        tick (m/s), accelerations their second differences over the tick squared (m/s²).
    """
    count = after_s.size
    positions = np.empty((count, 2, 3))
    for tick in range(count):
        t = after_s[tick]
        for plane in range(2):
            q = initial[plane] + rates[plane] * t + 0.5 * accelerations[plane] * t * t
            (lower_h, lower_v), (upper_h, upper_v) = _planar_sub_coms(
                q[0], q[1], q[2], q[3], l1_m[plane], ankle_horizontal_m[plane], ankle_vertical_m[plane]
            )
            positions[tick, 0, plane], positions[tick, 1, plane] = lower_h, upper_h
            if plane == 0:
                positions[tick, 0, 2], positions[tick, 1, 2] = lower_v, upper_v
    steps = positions[1:] - positions[:-1]
    return positions, steps, steps / tick_s, (steps[1:] - steps[:-1]) / (tick_s * tick_s)
