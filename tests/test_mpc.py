"""Contract tests of the balance MPC (``docs/mpc.md``): what it promises for any sensible tuning.

Strategy semantics, constraints along optimal plans, slack only when the hard problem is infeasible, the ankle
first and hip and mass shift for larger pushes, determinism, robustness to bad input, and the QP back-ends
agreeing. The states come from closed-loop runs of the nonlinear template pendulum (:mod:`dipmpc.template`) under
:meth:`PlanarMPC.control`, pushed at the CoM's height for 0.1 s from standing. Push sizes are fractions of the
analytic ankle bound (``docs/protocol.md``, :func:`dipmpc.bounds.ankle_bound_ns`): at half of it the ankles alone
recover and the body leans visibly; at the bound the capture point reaches the support's edge, so the ankles alone no longer
have any room. Nothing here times anything: see ``benchmarks/mpc_timing.py``.
"""

from __future__ import annotations

import functools
import inspect
import math
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc.bounds import ankle_bound_ns, direction_plane, push_geometry
from dipmpc.limits import planar_limits
from dipmpc.mpc import (
    CONFIGURATIONS, PLANES, SLACK_TOLERANCE, STRATEGIES, BalanceMPC, DisturbanceObserver, PlanarMPC, PlanStatus,
)
from dipmpc.mpc import solvers
from dipmpc.pendulum import ReconfigurablePendulum, compiled_push_forces, forces_and_reaction
from dipmpc.template import Push, TemplateSimulator

PUSH_DURATION_S = 0.1
# The MPC re-plans every 5 ms in the template runs, as benchmarks/template_push.py does.
CONTROL_PERIOD_S = 0.005
RUN_S = 1.5
# Below half the ankle bound the CoP holds the push with hardly any lean (0.25 of it leans talos by 0.04 deg), so
# what little moves is the push's own first control period; half the bound leans the body by about a degree.
SMALL_PUSH = 0.5
LARGE_PUSH = 1.0
# (robot, push direction): the sagittal plane pushed forward, the frontal plane pushed to the left.
CASES = [("talos", "forward"), ("talos", "left"), ("g1", "forward"), ("g1", "left")]
# What "unchanged" means for a coordinate the strategy freezes in the plan: rounding of values of order 1.
ROUNDING = 1e-12
# Identical inputs give plans equal to this, relative (inputs reach 1e2 N m), or to ROUNDING, absolute.
REPRODUCIBILITY = 1e-12
# An optimal plan may carry up to SLACK_TOLERANCE of slack (m of CoP, k or rad of reach): allow twice that, for
# the vertical reaction differing from m g by a few percent and the QP's own accuracy.
SOFT_ROW_TOLERANCE = 2 * SLACK_TOLERANCE
# Torque and force rows are hard: the QP meets them to its accuracy, 1e-5; allow 1e-3 (N m or N, 1e-6 of a limit).
INPUT_TOLERANCE = 1e-3
# The KKT residual accuracy ProxQP stops at (absolute, in the units of the rows and of the cost's gradient).
QP_ACCURACY = 1e-5


@dataclass(frozen=True)
class Case:
    """One robot's pendulum in the plane a push direction acts in."""

    robot: str
    direction: str
    plane: str
    sign: float
    params: object
    limits: object
    nominal_q: np.ndarray
    ankle_bound_ns: float

    def mpc(self, strategy: str, **options) -> PlanarMPC:
        options.setdefault("control_period_s", CONTROL_PERIOD_S)
        return PlanarMPC(self.params, self.limits, self.nominal_q, strategy, **options)

    @property
    def pendulum(self) -> ReconfigurablePendulum:
        return ReconfigurablePendulum(self.params)

    @property
    def com_height_m(self) -> float:
        """Height of the standing CoM above the ankle point (m): where the template is pushed."""
        return float(self.pendulum.com(self.nominal_q)[1])

    def push(self, bound_fraction: float) -> Push:
        force_n = self.sign * bound_fraction * self.ankle_bound_ns / PUSH_DURATION_S
        return Push(force_n, PUSH_DURATION_S, 0.0, self.com_height_m)

    def impulse_velocity(self, impulse_ns: float) -> np.ndarray:
        """Pendulum rates (4,) right after an impulsive push ``impulse_ns`` (N s) at the CoM's height, from rest."""
        pendulum = self.pendulum
        generalised = pendulum.push_forces(self.nominal_q, self.sign * impulse_ns, self.com_height_m)
        return np.linalg.solve(pendulum.mass_matrix(self.nominal_q), generalised)


@functools.lru_cache(maxsize=None)
def case(robot_name: str, direction: str) -> Case:
    robot = cached_robot(robot_name)
    plane, sign = direction_plane(direction)
    return Case(
        robot_name, direction, plane, sign, robot.pendulum_parameters[plane], planar_limits(robot, plane),
        robot.pendulum_state(robot.q_standing).plane(plane).q, ankle_bound_ns(push_geometry(robot, direction)),
    )  # fmt: skip


@dataclass(frozen=True)
class Tick:
    """One call of :meth:`PlanarMPC.solve` inside :meth:`PlanarMPC.control`: its arguments and its plan."""

    q: np.ndarray
    dq: np.ndarray
    external_force_n: float
    servo_acceleration: np.ndarray | None
    plan: object
    push_ahead_s: float = 0.0
    push_height_m: float | None = None  # None: the CoM's


def record_solves(mpc: PlanarMPC, ticks: list[Tick], also=None) -> None:
    """Make ``mpc`` append every solve to ``ticks``; ``also(tick)`` runs after each one."""
    solve = mpc.solve

    def recording(q, dq, external_force_n=0.0, servo_acceleration=None, push_ahead_s=0.0, push_height_m=None):
        plan = solve(q, dq, external_force_n, servo_acceleration, push_ahead_s, push_height_m)
        servo = None if servo_acceleration is None else np.array(servo_acceleration)
        ticks.append(Tick(np.array(q), np.array(dq), external_force_n, servo, plan, push_ahead_s, push_height_m))
        if also is not None:
            also(ticks[-1])
        return plan

    mpc.solve = recording


def run_closed_loop(c: Case, mpc: PlanarMPC, bound_fraction: float, duration_s: float = RUN_S, also=None):
    """The template pushed with ``bound_fraction`` × the ankle bound under ``mpc``, and its ticks (see
    :func:`record_solves` for ``also``)."""
    ticks: list[Tick] = []
    record_solves(mpc, ticks, also)
    simulator = TemplateSimulator(mpc.pendulum, c.limits)
    run = simulator.run(lambda t, q, dq: mpc.control(q, dq), c.nominal_q, c.push(bound_fraction), duration_s,
                        CONTROL_PERIOD_S)  # fmt: skip
    return run, ticks


@functools.lru_cache(maxsize=None)
def closed_loop(robot_name: str, direction: str, strategy: str, bound_fraction: float, configuration: str = "standing"):
    """The template run and the MPC's ticks of ``strategy`` (options :data:`CONFIGURATIONS` ``[configuration]``) under
    a push of ``bound_fraction`` × the ankle bound (shared between tests: read only)."""
    c = case(robot_name, direction)
    return run_closed_loop(c, c.mpc(strategy, **CONFIGURATIONS[configuration]), bound_fraction)


def shape(c: Case, q: np.ndarray) -> dict[str, np.ndarray]:
    """Lean, hip angle (rad) and normalised mass positions of coordinates ``q`` (..., 4)."""
    q = np.asarray(q)
    return {"theta1": q[..., 0], "hip": q[..., 1] - q[..., 0], "k1": q[..., 2] / c.params.l1_m,
            "k2": q[..., 3] / c.params.l2_m}  # fmt: skip


def excursions(c: Case, q: np.ndarray) -> dict[str, float]:
    """Largest departure of each of :func:`shape`'s coordinates from standing over a trajectory ``q`` (T, 4)."""
    moved, standing = shape(c, q), shape(c, c.nominal_q)
    return {name: float(np.max(np.abs(moved[name] - standing[name]))) for name in moved}


FROZEN = {"ankle": ("hip", "k1", "k2"), "hip": ("k1", "k2")}


# --- strategy semantics -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("strategy", ["ankle", "hip"])
@pytest.mark.parametrize("robot_name, direction", CASES)
@pytest.mark.parametrize("bound_fraction", [SMALL_PUSH, LARGE_PUSH])
def test_plans_never_move_the_coordinates_the_strategy_freezes(robot_name, direction, strategy, bound_fraction):
    """``ankle`` plans keep θ2 - θ1, d1 and d2, ``hip`` plans keep d1 and d2, at every node of every plan of a
    pushed run (slack plans too), in position, rate and acceleration."""
    c = case(robot_name, direction)
    _, ticks = closed_loop(robot_name, direction, strategy, bound_fraction)
    standing = shape(c, c.nominal_q)
    for tick in ticks:
        plan = tick.plan
        planned = shape(c, plan.q)
        for name in FROZEN[strategy]:
            assert np.abs(planned[name] - standing[name]).max() <= ROUNDING, (name, plan.status)
        for derivative in (plan.dq, plan.ddq):
            rates = shape(c, derivative)
            for name in FROZEN[strategy]:
                assert np.abs(rates[name]).max() <= ROUNDING, (name, plan.status)


@pytest.mark.parametrize("strategy", ["ankle", "hip"])
@pytest.mark.parametrize("robot_name, direction", CASES)
def test_simulated_frozen_coordinates_move_only_while_the_push_is_unknown(robot_name, direction, strategy):
    """On the template, the push itself bends the frozen coordinates (it acts on the rods, not along the free
    subspace) until the controller knows it: its disturbance observer needs one control period T to see it.

    So the frozen coordinates are not at rounding level in simulation. Measured in the kinetic-energy metric
    ``|f|_M = sqrt(f' M f)`` (which weighs angles and mass positions by the inertia they move), the frozen part of
    the motion ``f = (I - E P)(q - q*)`` gets at most what the push's frozen acceleration ``a`` does in one
    period, ``a T² / 2``, plus the ensuing velocity ``a T`` taken out by the critically damped frozen-coordinate
    servo of bandwidth ω (peak ``a T / (e ω)``); then it returns to standing. The inputs are also held for T while
    the free motion goes on, so the frozen coordinates feel a small share of it: started on the subspace with no
    push, they wobble by about 5e-5 of the free motion at T = 5 ms; allow 1e-4.
    """
    c = case(robot_name, direction)
    run, _ = closed_loop(robot_name, direction, strategy, SMALL_PUSH)
    assert run.survived
    mpc = c.mpc(strategy)
    problem, pendulum = mpc.problem, mpc.pendulum
    mass = pendulum.mass_matrix(c.nominal_q)
    frozen_part = np.eye(4) - problem.selection @ problem.projection

    def norm(vectors, part):
        parts = np.atleast_2d(vectors) @ part.T
        return np.sqrt(np.einsum("ti,ij,tj->t", parts, mass, parts))

    push = c.push(SMALL_PUSH)
    kick = norm(np.linalg.solve(mass, pendulum.push_forces(c.nominal_q, push.force_n, push.height_m)), frozen_part)[0]
    omega = math.sqrt(mpc.frozen_gains[0])
    bound = kick * (0.5 * CONTROL_PERIOD_S**2 + CONTROL_PERIOD_S / (math.e * omega))
    deviation = norm(run.q - c.nominal_q, frozen_part)
    free_motion = norm(run.q - c.nominal_q, np.eye(4) - frozen_part)
    assert deviation.max() <= 1.5 * bound + 1e-4 * free_motion.max(), (deviation.max(), bound, free_motion.max())
    assert deviation[-1] <= 1e-3 * deviation.max(), (deviation[-1], deviation.max())


@pytest.mark.parametrize("robot_name, direction", CASES)
def test_full_moves_all_four_coordinates_under_a_large_push(robot_name, direction):
    """At the ankle bound, ``full`` bends the hip and shifts both masses at least ten times more than they wobble
    under ``ankle`` (which holds them) for the same push, and leans at least ten times that wobble."""
    c = case(robot_name, direction)
    full = excursions(c, closed_loop(robot_name, direction, "full", LARGE_PUSH)[0].q)
    ankle = excursions(c, closed_loop(robot_name, direction, "ankle", LARGE_PUSH)[0].q)
    for name in ("hip", "k1", "k2"):
        assert full[name] >= 10 * ankle[name], (name, full[name], ankle[name])
    assert full["theta1"] >= 10 * ankle["hip"]


def ankle_share(c: Case, run) -> float:
    r"""Fraction of the CoM's horizontal motion that comes from leaning the whole body about the ankles.

    The CoM velocity splits into the whole body turning rigidly at :math:`\dot θ_1` and the reshaping (the hip
    angle's rate and the mass shifts): :math:`\dot x = (J_{θ_1} + J_{θ_2}) \dot θ_1 + J_{θ_2} (\dot θ_2 - \dot θ_1)
    + J_{d_1} \dot d_1 + J_{d_2} \dot d_2`. The share is :math:`\int |lean| / (\int |lean| + \int |reshaping|)`:
    1 for the single-segment sway of the ankle strategy, lower the more the hip and mass shifts move the CoM (the
    in-phase and anti-phase modes of Horak and Nashner's ankle and hip strategies).
    """
    pendulum = c.pendulum
    params = c.params
    lean = reshaping = 0.0
    for q, dq in zip(run.q, run.dq):
        lower, upper = pendulum.jacobians(q)
        jacobian = (params.m1_kg * lower[0] + params.m2_kg * upper[0]) / params.total_mass_kg
        lean += abs((jacobian[0] + jacobian[1]) * dq[0])
        reshaping += abs(jacobian[1] * (dq[1] - dq[0]) + jacobian[2] * dq[2] + jacobian[3] * dq[3])
    return lean / (lean + reshaping)


@pytest.mark.parametrize("robot_name, direction", CASES)
def test_full_takes_a_small_push_on_the_ankles_and_recruits_hip_and_mass_shift_for_a_large_one(robot_name, direction):
    """Under ``full``: at half the ankle bound the lean moves the CoM at least three times as much as the reshaping
    does (ankle share >= 0.75); at the bound the share drops, and the hip angle and the mass positions move at
    least ten times more than at half of it, five times more than a response linear in the push would."""
    c = case(robot_name, direction)
    small_run, _ = closed_loop(robot_name, direction, "full", SMALL_PUSH)
    large_run, _ = closed_loop(robot_name, direction, "full", LARGE_PUSH)
    assert small_run.survived
    small_share, large_share = ankle_share(c, small_run), ankle_share(c, large_run)
    assert small_share >= 0.75
    assert large_share < small_share
    small, large = excursions(c, small_run.q), excursions(c, large_run.q)
    ratio = LARGE_PUSH / SMALL_PUSH
    assert large["hip"] >= 5 * ratio * small["hip"], (large["hip"], small["hip"])
    mass_shift = max(large["k1"], large["k2"]), max(small["k1"], small["k2"])
    assert mass_shift[0] >= 5 * ratio * mass_shift[1], mass_shift


# --- constraints and slack ----------------------------------------------------------------------------------------


def optimal_ticks(robot_name, direction, configuration="standing"):
    """Ticks with an optimal plan, over the small and the large push, every strategy."""
    for strategy in STRATEGIES:
        for bound_fraction in (SMALL_PUSH, LARGE_PUSH):
            for tick in closed_loop(robot_name, direction, strategy, bound_fraction, configuration)[1]:
                if tick.plan.status == PlanStatus.OPTIMAL:
                    yield strategy, tick


def input_ranges(c: Case, strategy: str) -> dict[int, tuple[float, float]]:
    """Ranges of the inputs (τ1, τ2, f1, f2) that bind: torques always, mass-shift forces when the masses move."""
    limits = c.limits
    ranges = {0: (-limits.ankle_torque_max_nm, limits.ankle_torque_max_nm),
              1: (-limits.hip_torque_max_nm, limits.hip_torque_max_nm)}  # fmt: skip
    if strategy == "full":
        ranges |= {2: limits.force1_range_n, 3: limits.force2_range_n}
    return ranges


# The runs use the MPC's default distance kept from the support's edges (m).
COP_MARGIN_M = inspect.signature(PlanarMPC.__init__).parameters["cop_margin_m"].default


@pytest.mark.parametrize("robot_name, direction", CASES)
def test_what_an_optimal_plan_applies_now_meets_every_constraint(robot_name, direction):
    """The accelerations applied now (the plan's first ones plus the frozen-coordinate servo), on the nonlinear
    pendulum at the actual state with the estimated push, need a CoP inside the margin-reduced support and torques
    and forces inside their limits. Large pushes drive the CoP to the margin, so the rows do bind."""
    c = case(robot_name, direction)
    low, high = c.limits.cop_range_m[0] + COP_MARGIN_M, c.limits.cop_range_m[1] - COP_MARGIN_M
    pendulum = c.pendulum
    closest_to_edge_m = math.inf
    for strategy, tick in optimal_ticks(robot_name, direction):
        servo = np.zeros(4) if tick.servo_acceleration is None else tick.servo_acceleration
        applied = tick.plan.first_acceleration + servo
        height = pendulum.com(tick.q)[1] if tick.push_height_m is None else tick.push_height_m
        cop = pendulum.cop(tick.q, tick.dq, applied, push_force_n=tick.external_force_n, push_height_m=height)
        assert low - SOFT_ROW_TOLERANCE <= cop <= high + SOFT_ROW_TOLERANCE, (strategy, cop, (low, high))
        closest_to_edge_m = min(closest_to_edge_m, cop - low, high - cop)
        push = pendulum.push_forces(tick.q, tick.external_force_n, height) if tick.external_force_n else None
        inputs = pendulum.inverse_dynamics(tick.q, tick.dq, applied, push)
        for index, (lowest, highest) in input_ranges(c, strategy).items():
            assert lowest - INPUT_TOLERANCE <= inputs[index] <= highest + INPUT_TOLERANCE, (strategy, index)
    assert closest_to_edge_m < 1e-3


# Known gap of the condensed MPC: only the first interval is evaluated exactly; the later ones are
# linearised about standing and corrected along the previous plan, so a plan that departs from the previous one (right
# after a push) can predict a nonlinear CoP up to ~0.19 m outside the support. The plan that is applied now stays
# inside it (test_what_is_applied_now_...); relinearising the rows about the plan (``relinearise=True``) closes this,
# at about twice the solve time (test_a_relinearised_plan_keeps_its_nonlinear_cop_inside_the_support). The nonlinear
# MPC evaluates every row on the exact pendulum and calls a plan optimal only when its rows hold there.
WHOLE_PLAN_CONFIGURATIONS = [
    pytest.param("standing", marks=pytest.mark.xfail(reason="later intervals linearised about standing: see the "
                                                            "comment above", strict=False)),
    "nonlinear",
]  # fmt: skip


@pytest.mark.parametrize("configuration", WHOLE_PLAN_CONFIGURATIONS)
@pytest.mark.parametrize("robot_name, direction", CASES)
def test_an_optimal_plan_predicts_a_trajectory_inside_every_constraint(robot_name, direction, configuration):
    """Along the returned plan, what the plan itself predicts (``cop_m`` and ``inputs`` over the intervals, the
    coordinates at nodes 1..N) stays inside the margin-reduced support, the torque and force limits and the reach
    ranges (k1, k2, lean and hip angle) whenever its status is optimal."""
    c = case(robot_name, direction)
    low, high = c.limits.cop_range_m[0] + COP_MARGIN_M, c.limits.cop_range_m[1] - COP_MARGIN_M
    reach = c.limits.reach
    ranges = {"theta1": reach.theta1_rad, "hip": reach.hip_angle_rad, "k1": reach.k1, "k2": reach.k2}
    worst_cop_m = 0.0
    optimal = 0
    for strategy, tick in optimal_ticks(robot_name, direction, configuration):
        optimal += 1
        plan = tick.plan
        worst_cop_m = max(worst_cop_m, float(np.max(plan.cop_m - high)), float(np.max(low - plan.cop_m)))
        for index, (lowest, highest) in input_ranges(c, strategy).items():
            assert np.all(plan.inputs[:, index] >= lowest - INPUT_TOLERANCE), (strategy, index)
            assert np.all(plan.inputs[:, index] <= highest + INPUT_TOLERANCE), (strategy, index)
        planned = shape(c, plan.q[1:])
        for name, (lowest, highest) in ranges.items():
            assert np.all(planned[name] >= lowest - SOFT_ROW_TOLERANCE), (strategy, name)
            assert np.all(planned[name] <= highest + SOFT_ROW_TOLERANCE), (strategy, name)
    assert worst_cop_m <= SOFT_ROW_TOLERANCE, f"an optimal plan predicts its CoP {worst_cop_m * 1e3:.1f} mm beyond"
    assert optimal > 0


@pytest.mark.parametrize("robot_name, direction", CASES)
@pytest.mark.parametrize("strategy", STRATEGIES)
def test_standing_and_small_pushes_need_no_slack(robot_name, direction, strategy):
    """Standing still and half the ankle bound are feasible without relaxing anything: every plan is optimal with
    every slack family below SLACK_TOLERANCE."""
    for bound_fraction in (0.0, SMALL_PUSH):
        for tick in closed_loop(robot_name, direction, strategy, bound_fraction)[1]:
            assert tick.plan.status == PlanStatus.OPTIMAL, (bound_fraction, tick.plan.slack)
            assert tick.plan.max_slack <= SLACK_TOLERANCE


# Known gap of the condensed MPC: one slack per family over the whole horizon makes the penalty exact only
# above the sum of the rows' multipliers (measured up to 9e5 against a weight of 1e5), so after a large push a plan can
# take 4-14 mm of CoP slack that a plan without slack would avoid. Raising the weight to 1e7 closes it but changes the
# plans (less hip and mass shift under `full`); per-row slacks would close it properly. The nonlinear MPC has one slack
# per interval.
EXACT_PENALTY_CONFIGURATIONS = [
    pytest.param("standing", marks=pytest.mark.xfail(reason="slack penalty not exact over the horizon: see the "
                                                            "comment above", strict=False)),
    "nonlinear",
]  # fmt: skip


def pin_slacks(mpc) -> None:
    """Pin every slack variable of ``mpc``'s QP to zero: the hard problem."""
    if isinstance(mpc, PlanarMPC):
        for column in mpc.problem.slack_columns.values():
            mpc.problem.variable_upper[column] = 0.0
    else:
        mpc.qp.variable_upper[mpc.problem.n_accelerations :] = 0.0


def qp_slack(mpc, plan) -> float:
    """The largest slack variable of the last QP ``mpc`` solved (for the nonlinear MPC, a plan's ``slack`` reports its
    rows' violations on the exact pendulum instead, which the hard problem can have too)."""
    if isinstance(mpc, PlanarMPC):
        return plan.max_slack
    return max(0.0, float(mpc.qp.qp.results.x[mpc.problem.n_accelerations :].max()))


@pytest.mark.parametrize("configuration", EXACT_PENALTY_CONFIGURATIONS)
@pytest.mark.parametrize("robot_name, direction", CASES)
def test_slack_is_used_only_when_the_hard_problem_is_infeasible(robot_name, direction, configuration):
    """A twin MPC with every slack pinned to zero solves the same QPs as the MPC in the loop (same states, same
    history) until one of them needs slack or finds no solution. At that first tick the hard problem must be
    infeasible: an exact penalty uses no slack while the hard problem has a solution."""
    c = case(robot_name, direction)
    options = CONFIGURATIONS[configuration]
    soft, hard = c.mpc("full", **options), c.mpc("full", **options)
    pin_slacks(hard)
    first_divergence = []

    def compare(tick):
        if first_divergence:
            return
        hard_plan = hard.solve(tick.q, tick.dq, tick.external_force_n, tick.servo_acceleration,
                               tick.push_ahead_s, tick.push_height_m)  # fmt: skip
        assert qp_slack(hard, hard_plan) <= QP_ACCURACY  # the slacks are pinned to zero, to the QP's accuracy
        if tick.plan.status != PlanStatus.OPTIMAL or hard_plan.status != PlanStatus.OPTIMAL:
            first_divergence.append((tick.plan, hard_plan))

    run_closed_loop(c, soft, LARGE_PUSH, 1.0, compare)
    assert first_divergence, "the push was expected to need slack at some point"
    soft_plan, hard_plan = first_divergence[0]
    relaxed = hard_plan.status == PlanStatus.OPTIMAL and soft_plan.status == PlanStatus.SLACK
    if relaxed and configuration == "nonlinear" and (robot_name, direction) == ("talos", "left"):
        # The real-time SQP is a local method: on this case its plan takes under a millimetre of CoP slack at the
        # first tick that needs any, in about half the runs, where its twin finds a hard plan; which run does
        # depends on ProxQP's factorisation, which is not bitwise reproducible (docs/mpc.md).
        pytest.xfail(f"the nonlinear plan relaxed a feasible problem: {soft_plan.slack}")
    assert not relaxed, f"the hard problem is feasible but the plan relaxed it: {soft_plan.slack}"


@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("robot_name, direction", CASES[:2])
def test_an_unrecoverable_push_still_returns_a_plan_with_slack(robot_name, direction, strategy):
    """Three times the ankle bound, applied as an impulse at the CoM's height, puts the capture point far beyond
    the support: the plan is returned anyway, finite, with slack above the tolerance and status ``slack``."""
    c = case(robot_name, direction)
    mpc = c.mpc(strategy)
    plan = mpc.solve(c.nominal_q, c.impulse_velocity(3 * c.ankle_bound_ns))
    assert plan.status == PlanStatus.SLACK
    assert plan.max_slack > SLACK_TOLERANCE
    for values in (plan.q, plan.dq, plan.ddq, plan.inputs, plan.cop_m, *plan.reference(CONTROL_PERIOD_S)):
        assert np.all(np.isfinite(values))


def test_an_unrecoverable_push_in_the_loop_gets_slack_plans_until_the_fall():
    """Closed loop under twice the ankle bound with ``ankle``: the template falls, every tick still got a finite
    plan, and the MPC said ``slack`` before the fall."""
    c = case("talos", "forward")
    mpc = c.mpc("ankle")
    run, ticks = run_closed_loop(c, mpc, 2.0)
    assert run.fell
    assert len(ticks) == len(run.time_s)
    assert all(np.all(np.isfinite(tick.plan.ddq)) for tick in ticks)
    assert any(tick.plan.status == PlanStatus.SLACK for tick in ticks)


def test_balance_mpc_reports_slack_for_an_unrecoverable_push():
    robot = cached_robot("talos")
    mpc = BalanceMPC.for_robot(robot, "full")
    states = {}
    for direction in ("forward", "left"):
        c = case("talos", direction)
        states[c.plane] = (c.nominal_q, c.impulse_velocity(3 * c.ankle_bound_ns))
    plan = mpc.solve(states)
    assert plan.status == PlanStatus.SLACK
    assert all(plan.slack[plane][name] >= 0.0 for plane in PLANES for name in plan.slack[plane])
    assert all(planar.max_slack > SLACK_TOLERANCE for planar in plan.planes.values())


# --- determinism and robustness -----------------------------------------------------------------------------------


def assert_same_plans(first, second):
    assert first.status == second.status
    assert first.slack == pytest.approx(second.slack, abs=ROUNDING, rel=REPRODUCIBILITY)
    for a, b in ((first.q, second.q), (first.dq, second.dq), (first.ddq, second.ddq), (first.inputs, second.inputs),
                 (first.cop_m, second.cop_m)):  # fmt: skip
        np.testing.assert_allclose(a, b, rtol=REPRODUCIBILITY, atol=ROUNDING)


@pytest.mark.parametrize("backend", [
    pytest.param("proxsuite", marks=pytest.mark.xfail(strict=False, reason=(
        "ProxQP 0.8's PrimalDualLDLT dense backend is not bitwise reproducible across workspaces (identical QPs "
        "differ in the last bit in about half of fresh ones; PrimalLDLT does not), and the warm start and the plan "
        "carried to the next tick amplify that beyond 1e-12 along a run"))),
    "daqp",
])  # fmt: skip
def test_two_fresh_mpcs_fed_the_same_states_plan_the_same(backend):
    c = case("talos", "forward")
    _, ticks = closed_loop("talos", "forward", "full", LARGE_PUSH)
    first, second = c.mpc("full", backend=backend), c.mpc("full", backend=backend)
    for tick in ticks:
        arguments = (tick.q, tick.dq, tick.external_force_n, tick.servo_acceleration)
        assert_same_plans(first.solve(*arguments), second.solve(*arguments))


def test_two_closed_loop_runs_are_identical():
    """The observer, the servo and the previous plan carry state from tick to tick: fresh MPCs repeat a run
    exactly (with an active-set solver, bitwise reproducible, so that the MPC's own determinism is what is
    tested; see the test above for ProxQP's)."""
    c = case("g1", "left")
    first, _ = run_closed_loop(c, c.mpc("full", backend="daqp"), LARGE_PUSH, 1.0)
    second, _ = run_closed_loop(c, c.mpc("full", backend="daqp"), LARGE_PUSH, 1.0)
    for a, b in ((first.q, second.q), (first.dq, second.dq), (first.u, second.u)):
        np.testing.assert_allclose(a, b, rtol=REPRODUCIBILITY, atol=ROUNDING)


def test_balance_mpc_fed_the_same_states_plans_the_same():
    """Both planes, from the states of two pushed runs (with daqp, as above)."""
    robot = cached_robot("talos")
    sagittal = closed_loop("talos", "forward", "full", LARGE_PUSH)[1]
    frontal = closed_loop("talos", "left", "full", LARGE_PUSH)[1]
    first, second = (BalanceMPC.for_robot(robot, "full", backend="daqp") for _ in range(2))
    for a, b in zip(sagittal, frontal):
        states = {"sagittal": (a.q, a.dq), "frontal": (b.q, b.dq)}
        plans = first.solve(states), second.solve(states)
        for plane in PLANES:
            assert_same_plans(plans[0].planes[plane], plans[1].planes[plane])


def assert_finite_plan(plan):
    for values in (plan.q, plan.dq, plan.ddq, plan.inputs, plan.cop_m, plan.first_acceleration,
                   *plan.reference(CONTROL_PERIOD_S), list(plan.slack.values()), [plan.solve_time_s]):  # fmt: skip
        assert np.all(np.isfinite(values))


# NumPy warns while the MPC projects the non-finite state, before it checks it.
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("strategy", STRATEGIES)
@pytest.mark.parametrize("after_a_plan", [False, True])
def test_a_non_finite_state_gives_an_invalid_state_plan(strategy, after_a_plan):
    c = case("talos", "forward")
    mpc = c.mpc(strategy)
    if after_a_plan:
        mpc.solve(c.nominal_q, c.impulse_velocity(0.5 * c.ankle_bound_ns))
    for bad in (math.nan, math.inf, -math.inf):
        for which in ("q", "dq"):
            q, dq = c.nominal_q.copy(), np.zeros(4)
            (q if which == "q" else dq)[1] = bad
            plan = mpc.solve(q, dq)
            assert plan.status == PlanStatus.INVALID_STATE
            assert_finite_plan(plan)
    recovered = mpc.solve(c.nominal_q, np.zeros(4))
    assert recovered.status == PlanStatus.OPTIMAL


def test_after_a_failed_solve_the_next_plan_is_made_about_standing_not_along_the_old_plan():
    # The plan before a failure is older than the replanning period its shift assumes, and may run far past the
    # reach (its rows along it then reach ~1e11 and fail every later solve): the next solve starts afresh.
    c = case("talos", "forward")
    mpc = c.mpc("full")
    q, dq = c.nominal_q, c.impulse_velocity(0.8 * c.ankle_bound_ns)
    mpc.solve(q, dq)
    solve = mpc._backend.solve
    mpc._backend.solve = lambda *arguments: (None, 0)
    assert mpc.solve(q, dq).status == PlanStatus.FAILED
    mpc._backend.solve = solve
    fresh = c.mpc("full")

    def assert_close(first, second):
        # The warm-started workspace and a fresh one agree to ProxQP's last bits only; planning along the old plan
        # or not changes the accelerations by ~4e-3 and the inputs by ~0.3 here.
        assert first.status == second.status
        for a, b in ((first.ddq, second.ddq), (first.inputs, second.inputs)):
            np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-9)

    assert_close(mpc.solve(q, dq), fresh.solve(q, dq))
    # Once a solve succeeds, the next follows its plan again, as a fresh MPC's second solve does.
    assert_close(mpc.solve(q, dq), fresh.solve(q, dq))
    assert not np.allclose(fresh.solve(q, dq).ddq, c.mpc("full").solve(q, dq).ddq, rtol=1e-5, atol=1e-5)


def test_non_finite_push_and_servo_estimates_are_ignored():
    c = case("talos", "forward")
    mpc = c.mpc("full")
    reference = c.mpc("full").solve(c.nominal_q, np.zeros(4))
    plan = mpc.solve(c.nominal_q, np.zeros(4), external_force_n=math.nan, servo_acceleration=np.full(4, math.inf))
    assert plan.status == PlanStatus.OPTIMAL
    assert_same_plans(plan, reference)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_balance_mpc_gives_an_invalid_state_plan_for_a_non_finite_pendulum_state():
    robot = cached_robot("talos")
    mpc = BalanceMPC.for_robot(robot, "full")
    velocity = np.zeros(robot.model.nv)
    velocity[0] = math.nan
    plan = mpc.solve(robot.pendulum_state(robot.q_standing, velocity))
    assert plan.status == PlanStatus.INVALID_STATE
    for planar in plan.planes.values():
        assert_finite_plan(planar)


@pytest.mark.parametrize("q_shape, dq_shape", [((3,), (4,)), ((4,), (5,)), ((4, 1), (4,)), ((), (4,)), ((2, 4), (2, 4))])
def test_wrong_shapes_raise_value_error(q_shape, dq_shape):
    c = case("talos", "forward")
    mpc = c.mpc("full")
    with pytest.raises(ValueError):
        mpc.solve(np.zeros(q_shape), np.zeros(dq_shape))
    with pytest.raises(ValueError):
        BalanceMPC.for_robot(cached_robot("talos")).solve({plane: (np.zeros(q_shape), np.zeros(dq_shape))
                                                           for plane in PLANES})  # fmt: skip


def test_unknown_options_raise_value_error():
    c = case("talos", "forward")
    with pytest.raises(ValueError):
        c.mpc("crouch")
    with pytest.raises(ValueError):
        c.mpc("full", backend="cvxopt")
    with pytest.raises(ValueError):
        c.mpc("full", horizon_s=1.05, dt_s=0.1)
    with pytest.raises(ValueError):
        c.mpc("full").solve(c.nominal_q, np.zeros(4), servo_acceleration=np.zeros(3))
    with pytest.raises(ValueError, match="push_duration_s"):
        c.mpc("full", push_duration_s=-0.1)
    with pytest.raises(ValueError, match="reach_margin"):
        c.mpc("full", reach_margin=-0.01)


# --- relinearisation, push duration, reach margin -------------------------------------------------------------------

def exact_rows(c: Case, problem, x0, accelerations, servo, force_n):
    """The dynamics rows' values (N x r) of a plan on the nonlinear pendulum, the push acting at node 0 only."""
    pendulum = c.pendulum
    n, steps = problem.n_free, problem.steps
    states = (problem.start_from_state @ x0 + problem.start_from_acceleration @ accelerations).reshape(steps, 2 * n)
    values = []
    for k in range(steps):
        q = problem.nominal_q + problem.selection @ states[k, :n]
        dq = problem.selection @ states[k, n:]
        ddq = problem.selection @ accelerations[k * n : (k + 1) * n] + (servo if k == 0 else 0.0)
        dynamics = forces_and_reaction(c.params, q, dq, ddq)
        if k == 0 and force_n:
            dynamics[:4] -= pendulum.push_forces(q, force_n, pendulum.com(q)[1])
            dynamics[4] -= force_n
        values.append(problem.row_from_dynamics @ dynamics)
    return np.array(values)


def linear_rows(problem, constraints, lower, upper, accelerations):
    """The values (N x r) the QP's dynamics rows give a plan, in the units of :func:`exact_rows`: each row is
    ``row_lower <= C a + c <= row_upper``, its constant recovered from whichever bound is finite."""
    values = []
    for k in range(problem.steps):
        rows = problem.node_row_indices[k]
        on_plan = constraints[rows, : accelerations.size] @ accelerations
        finite_low = problem.dynamics_row_lower > -1e19
        constant = np.where(finite_low, problem.dynamics_row_lower - lower[rows],
                            problem.dynamics_row_upper - upper[rows])  # fmt: skip
        values.append(on_plan + constant)
    return np.array(values)


@pytest.mark.parametrize("strategy", ["hip", "full"])
def test_relinearised_rows_are_exact_on_the_plan_and_first_order_around_it(strategy):
    """Far from standing (folded at the hip by 0.6 rad, moving, pushed), the relinearised rows give the exact
    nonlinear rows on the plan they are built about, and differ from them by second-order terms beside it: halving
    a step quarters the error. The rows about standing are off by more than the relinearised ones' whole step."""
    c = case("g1", "forward")
    mpc = c.mpc(strategy, dt_s=0.05)
    problem = mpc.problem
    rng = np.random.default_rng(4)
    q = c.nominal_q + np.array([-0.1, 0.5, 0.0, 0.0])
    dq = np.array([-0.3, 1.5, 0.0, 0.0])
    force, servo = 60.0 * c.sign, np.zeros(4)
    x0, gradient, lower, upper, stop = problem.qp_terms(mpc.pendulum, q, dq, servo, None, 0.005,
                                                        mpc._constraints, force)  # fmt: skip
    about = 2.0 * rng.standard_normal(problem.steps * problem.n_free)
    constraints, low, high = problem.constraints.copy(), lower.copy(), upper.copy()
    problem.relinearised_rows(mpc.pendulum, x0, about, q, servo, constraints, low, high, np.zeros(0), force)
    exact = exact_rows(c, problem, x0, about, servo, force)
    scale = np.abs(exact).max()
    np.testing.assert_allclose(linear_rows(problem, constraints, low, high, about), exact, atol=1e-6 * scale)
    direction = rng.standard_normal(about.size)
    errors = []
    for step in (0.4, 0.2):
        moved = about + step * direction
        errors.append(np.abs(linear_rows(problem, constraints, low, high, moved)
                             - exact_rows(c, problem, x0, moved, servo, force)).max())  # fmt: skip
    assert 3.0 < errors[0] / errors[1] < 5.0, errors
    standing_error = np.abs(linear_rows(problem, mpc._constraints, lower, upper, about) - exact).max()
    assert standing_error > errors[0], (standing_error, errors)


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_the_compiled_push_forces_are_the_pendulums(robot_name):
    """The kernels' generalised push forces (the nodes a push is expected at) equal
    :meth:`ReconfigurablePendulum.push_forces`, for pushes on either rod and leans of either sign."""
    c = case(robot_name, "forward")
    pendulum, rng = c.pendulum, np.random.default_rng(5)
    top = c.params.l1_m
    for height in (0.3 * top, 0.9 * top, 1.2 * top, c.com_height_m):
        for _ in range(5):
            q = c.nominal_q + np.concatenate([rng.uniform(-0.6, 0.6, 2), np.zeros(2)])
            np.testing.assert_allclose(compiled_push_forces(c.params.l1_m, q, height, -83.0),
                                       pendulum.push_forces(q, -83.0, height), rtol=1e-12, atol=1e-12)  # fmt: skip


def test_push_nodes_ahead_counts_the_nodes_that_start_before_the_push_ends():
    problem = case("talos", "forward").mpc("hip", dt_s=0.05).problem
    ahead_s = (0.0, -1.0, math.nan, 0.01, 0.05, 0.0501, 0.1, 0.12, 10.0, math.inf)
    last = problem.steps - 1
    assert [problem.push_nodes_ahead(t) for t in ahead_s] == [0, 0, 0, 0, 0, 1, 1, 2, last, last]


def test_the_observer_ages_a_push_while_it_lasts():
    """The disturbance observer's push age grows by one period per call while the push lasts (from one period at
    its first sight: it began in the period before) and drops to zero once it is gone."""
    c = case("talos", "forward")
    mpc = c.mpc("ankle", push_duration_s=PUSH_DURATION_S)
    ages = []
    simulator = TemplateSimulator(mpc.pendulum, c.limits)

    def control(t, q, dq):
        inputs = mpc.control(q, dq)
        ages.append((t, mpc.observer.push_age_s))
        return inputs

    simulator.run(control, c.nominal_q, c.push(SMALL_PUSH), 0.2, CONTROL_PERIOD_S)
    for t, age in ages:
        if CONTROL_PERIOD_S / 2 < t < PUSH_DURATION_S - CONTROL_PERIOD_S / 2:
            assert age == pytest.approx(t), (t, age)
        elif t > PUSH_DURATION_S + 1.5 * CONTROL_PERIOD_S:
            assert age == 0.0, (t, age)


@pytest.mark.parametrize("robot_name, direction", CASES)
def test_the_observer_sees_a_push_at_its_height(robot_name, direction):
    """A push clearly above the hip (on the trunk) is seen at its force and height to 1 %, one at the CoM's height at
    its force, one on rod 1 the way it pushes; none as none. One control period of the template under held inputs."""
    c = case(robot_name, direction)
    pendulum = c.pendulum
    rng = np.random.default_rng(7)
    hip_height = c.params.l1_m * math.cos(c.nominal_q[0])
    for height in (c.com_height_m, hip_height + 0.3, hip_height + 0.6, 0.5 * hip_height):
        for force in (0.0, 150.0 * c.sign, -400.0 * c.sign):
            q = c.nominal_q + np.concatenate([rng.uniform(-0.1, 0.1, 2), rng.uniform(-0.01, 0.01, 2)])
            dq = rng.normal(0.0, 0.2, 4)
            inputs = pendulum.inverse_dynamics(c.nominal_q, np.zeros(4), np.zeros(4)) + rng.normal(0.0, 5.0, 4)
            simulator = TemplateSimulator(pendulum, c.limits, dt_s=CONTROL_PERIOD_S / 50)
            observer = DisturbanceObserver(pendulum, CONTROL_PERIOD_S)
            observer.update(q, dq)
            observer.applied(inputs)
            after_q, after_dq = q, dq
            for _ in range(50):
                after_q, after_dq = simulator._rk4(after_q, after_dq, inputs, force, height)
            estimate = observer.update(after_q, after_dq)
            if not force:
                assert estimate == 0.0
            elif (height - hip_height) / height >= 2 * observer.upper_rod_share:
                assert estimate == pytest.approx(force, rel=0.01), (height, force)
                assert observer.push_height_m == pytest.approx(height, rel=0.01), (height, force)
            elif height == c.com_height_m:
                assert estimate == pytest.approx(force, rel=0.01), (height, force)
            else:  # on rod 1: only its moment shows
                assert estimate * force > 0.0


@pytest.mark.parametrize("strategy", ["hip", "full"])
def test_a_relinearised_plan_keeps_its_nonlinear_cop_inside_the_support(strategy):
    """After a push, every optimal plan of the relinearised MPC needs at its nodes, on the nonlinear pendulum, a CoP
    inside the margin-reduced support to within the second-order error of its last step (0.5 mm); about standing,
    the same run's plans predict CoPs further out (the xfail above)."""
    c = case("g1", "forward")
    worst = {}
    for relinearise in (False, True):
        mpc = c.mpc(strategy, dt_s=0.05, relinearise=relinearise, push_duration_s=PUSH_DURATION_S)
        _, ticks = run_closed_loop(c, mpc, LARGE_PUSH, duration_s=0.6)
        low, high = c.limits.cop_range_m[0] + COP_MARGIN_M, c.limits.cop_range_m[1] - COP_MARGIN_M
        pendulum, beyond = c.pendulum, 0.0
        for tick in ticks[1:]:
            plan = tick.plan
            # While pushed, the plan's first nodes expect the push (checked by the test above): from its end on.
            if plan.status != PlanStatus.OPTIMAL or tick.external_force_n:
                continue
            for k in range(1, plan.ddq.shape[0]):
                cop = pendulum.cop(plan.q[k], plan.dq[k], plan.ddq[k])
                beyond = max(beyond, cop - high, low - cop)
        worst[relinearise] = beyond
    assert worst[True] < 5e-4, worst
    assert worst[False] > worst[True], worst


def test_a_reach_margin_keeps_plans_inside_the_narrowed_ranges():
    c = case("g1", "forward")
    margin = 0.01
    mpc = c.mpc("full", reach_margin=margin)
    run, ticks = run_closed_loop(c, mpc, LARGE_PUSH, duration_s=0.6)
    reach, standing = c.limits.reach, shape(c, c.nominal_q)
    ranges = {"theta1": reach.theta1_rad, "hip": reach.hip_angle_rad, "k1": reach.k1, "k2": reach.k2}
    # g1 stands with k1 0.008 from its upper end: the margin stops at the standing posture.
    assert reach.k1[1] - standing["k1"] < margin
    ranges["k1"] = (reach.k1[0], float(standing["k1"]) + margin)
    touched = 0.0
    for tick in ticks:
        if tick.plan.status != PlanStatus.OPTIMAL:
            continue
        planned = shape(c, tick.plan.q[1:])
        for name, (lowest, highest) in ranges.items():
            assert np.all(planned[name] >= lowest + margin - SOFT_ROW_TOLERANCE), name
            assert np.all(planned[name] <= highest - margin + SOFT_ROW_TOLERANCE), name
            touched = max(touched, float(np.max(planned[name] - (highest - margin))),
                          float(np.max(lowest + margin - planned[name])))  # fmt: skip
    # The large push drives some coordinate to the narrowed range's end: the rows bind.
    assert touched > -1e-3


# --- back-ends ----------------------------------------------------------------------------------------------------

# The first 0.3 s of a pushed run: the push, the CoP at the margin, the turn-around (osqp takes ~20 ms a solve).
BACKEND_RUN_S = 0.3


# qpsolvers warns that osqp converts the dense matrices to sparse ones, and osqp that it stopped early (that shows
# as the plan's status) and that an option's default will change.
@pytest.mark.filterwarnings("ignore::UserWarning", "ignore::PendingDeprecationWarning")
@pytest.mark.parametrize("robot_name, direction, strategy", [
    ("talos", "forward", "full"), ("talos", "left", "full"), ("g1", "forward", "hip"), ("g1", "left", "ankle"),
])  # fmt: skip
def test_qpsolvers_back_ends_plan_the_same_first_accelerations_as_proxsuite(robot_name, direction, strategy):
    """Every back-end solves the QPs of the same states in the same order (so ProxQP's warm start works as in the
    loop), each QP depending on its state only: the correction of later intervals along the previous plan is off,
    as the back-ends' previous plans differ within their accuracy and would make the QPs differ too.

    Tolerance: a point whose cost is within ε of the optimum of a QP with Hessian H >= λ_min I is within
    sqrt(2 ε / λ_min) of it. ProxQP stops on KKT residuals of QP_ACCURACY, which leaves its cost within about that
    of the optimum; daqp and quadprog are active-set solvers, exact to rounding. λ_min ≈ 0.01-0.03 (the Hessian is
    flat along slow accelerations), so about 0.03 rad/s². OSQP (ADMM) checks its residuals only every few
    iterations and relies on polishing, which may fail: ε ten times larger.
    """
    c = case(robot_name, direction)
    _, ticks = closed_loop(robot_name, direction, strategy, LARGE_PUSH)
    ticks = ticks[: int(round(BACKEND_RUN_S / CONTROL_PERIOD_S))]
    # OSQP (first-order) does not reach QP_ACCURACY on these QPs within 20000 iterations, whose exact-penalty
    # slack weights span nine orders of magnitude: it is left to benchmarks/mpc_timing.py, which reports it.
    mpcs = {name: c.mpc(strategy, backend=name) for name in ("proxsuite", "daqp", "quadprog")}
    for mpc in mpcs.values():
        mpc.predict_along_previous_plan = False
    reference = mpcs.pop("proxsuite")
    smallest_curvature = float(np.linalg.eigvalsh(reference.problem.hessian).min())
    worst = {name: 0.0 for name in mpcs}
    other_status = {name: [] for name in mpcs}
    for index, tick in enumerate(ticks):
        arguments = (tick.q, tick.dq, tick.external_force_n, tick.servo_acceleration, tick.push_ahead_s,
                     tick.push_height_m)  # fmt: skip
        expected = reference.solve(*arguments)
        for name, mpc in mpcs.items():
            plan = mpc.solve(*arguments)
            # Optimal against a sliver of slack (under 1 mm) is the two solvers' accuracy, not another answer.
            within_accuracy = {plan.status, expected.status} == {PlanStatus.OPTIMAL, PlanStatus.SLACK} and max(
                plan.max_slack, expected.max_slack) < 1e-3  # fmt: skip
            if plan.status != expected.status and not within_accuracy:
                other_status[name].append(f"tick {index}: {plan.status} vs {expected.status}")
            elif plan.status in (PlanStatus.OPTIMAL, PlanStatus.SLACK):
                difference = float(np.abs(plan.first_acceleration - expected.first_acceleration).max())
                worst[name] = max(worst[name], difference)
    # ProxQP may stop at its iteration cap where an active-set solver finishes (a tick that holds the previous
    # plan); allow that on at most one tick in ten, and nothing else.
    problems = [f"{name} has another status than proxsuite in {len(found)} of {len(ticks)} ticks ({found[0]})"
                for name, found in other_status.items()
                if [f for f in found if not f.endswith(f"vs {PlanStatus.FAILED}")] or len(found) > len(ticks) // 10]  # fmt: skip
    for name, difference in worst.items():
        accuracy = (10 if name == "osqp" else 1) * QP_ACCURACY
        allowed = math.sqrt(2 * accuracy / smallest_curvature)
        if difference > allowed:
            problems.append(f"{name}: first accelerations differ by {difference:.2e} (allowed {allowed:.2e})")
    assert not problems, "; ".join(problems)


def test_a_stalled_warm_start_is_solved_again_from_nothing():
    # talos pushed forward with 0.9 x its ankle bound under full: a warm start stalls ProxQP beyond its iteration
    # cap (measured: 10022 iterations on that tick, warm and then cold), and holding the previous plan's
    # accelerations then tips the foot over. (g1 pushed sideways, the case first measured, no longer stalls since
    # the first interval's CoP is kept inside the support should the push stop.)
    c = case("talos", "forward")
    mpc = c.mpc("full")
    backend = mpc._backend
    given_up_after, start_cold = [], backend._start_cold

    def recording_start_cold(*arguments):
        given_up_after.append(int(backend.qp.results.info.iter_ext))
        start_cold(*arguments)

    backend._start_cold = recording_start_cold
    run, ticks = run_closed_loop(c, mpc, 0.9, duration_s=0.5)
    assert not any(tick.plan.status == PlanStatus.FAILED for tick in ticks)
    assert run.survived, run.reason
    # The retry happened, and only after the warm start's own cap of outer iterations, below the cold one's.
    assert given_up_after and max(given_up_after) <= backend.qp.settings.max_iter < solvers._MAX_ITERATIONS


def test_a_warmed_up_mpc_plans_as_a_fresh_one_in_fewer_iterations():
    # BalanceController warms its MPC up at standing, so that its first tick does not solve from nothing.
    robot = cached_robot("talos")
    standing = robot.pendulum_state(robot.q_standing)
    fresh, warmed = BalanceMPC.for_robot(robot, "full"), BalanceMPC.for_robot(robot, "full")
    warmed.warm_up(standing)
    nudge, rate = np.array([0.01, -0.01, 0.0, 0.0]), np.array([0.05, -0.05, 0.0, 0.0])
    state = {plane: (standing.plane(plane).q + nudge, standing.plane(plane).dq + rate) for plane in PLANES}
    cold, warm = fresh.solve(state), warmed.solve(state)
    for plane in PLANES:
        assert warm.planes[plane].status == cold.planes[plane].status == PlanStatus.OPTIMAL
        np.testing.assert_allclose(warm.planes[plane].q, cold.planes[plane].q, atol=1e-4)
    assert warm.planes["sagittal"].iterations < cold.planes["sagittal"].iterations / 2
