"""Balance MPC: a QP per tick that plans the pendulum's leans and mass shifts (``docs/mpc.md``).

:class:`PlanarMPC` plans one plane; :class:`BalanceMPC` runs one per plane (sagittal and frontal are
independent in the model). Strategies are the same QP with coordinates frozen: ``ankle`` (the rods turn
together and the masses stay: the linear/ankle inverted pendulum), ``hip`` (both leans free: the classic double
inverted pendulum) and ``full`` (leans and mass positions free: the reconfigurable pendulum).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property
from typing import Mapping

import numpy as np

from ..limits import PlanarLimits, planar_limits
from ..mapping import PendulumState
from ..pendulum import ACTUATION, PendulumParameters, ReconfigurablePendulum
from .problem import SLACKS, STRATEGIES, CondensedProblem, MPCWeights, build_problem
from .solvers import BACKENDS, make_backend

PLANES = ("sagittal", "frontal")
# Named sets of PlanarMPC / BalanceMPC options. "standing", the defaults: 0.1 s intervals, later rows about standing,
# pushes expected to stop at once; what the robot loop runs (median ~150-220 µs a solve, both planes).
# "relinearised": 0.05 s intervals, rows relinearised about each tick's first plan, a detected push expected to last
# the benchmark protocol's 0.1 s, 0.01 kept from the reach ranges' ends: the hip strategy recovers from pushes
# 2-14 % larger on the template (docs/template_push_relinearised.json), for 5-8x the solve time.
# "nonlinear": multiple shooting of the exact pendulum by real-time SQP (dipmpc/mpc/nonlinear.py, docs/nonlinear_mpc.md).
CONFIGURATIONS = {
    "standing": {},
    "relinearised": {"dt_s": 0.05, "relinearise": True, "push_duration_s": 0.1, "reach_margin": 0.01},
    "nonlinear": {"nonlinear": True, "dt_s": 0.05, "push_duration_s": 0.1, "reach_margin": 0.01,
                  "later_cop_margin_m": 0.01},
}
# Slack below this counts as none (m of CoP, or k / rad for the reach): ten times the QP's accuracy.
SLACK_TOLERANCE = 1e-4


class PlanStatus:
    """What a plan's status says."""

    OPTIMAL = "optimal"  # every constraint met
    SLACK = "slack"  # feasible only by relaxing constraints: the push is beyond what the model can recover
    FAILED = "failed"  # the solver did not converge: the plan holds the current state
    INVALID_STATE = "invalid_state"  # NaN or infinite state: the plan holds still

    ORDER = (OPTIMAL, SLACK, FAILED, INVALID_STATE)


@dataclass(frozen=True)
class PlanarPlan:
    """The answer of one plane's MPC.

    Predicted quantities are arrays over the horizon's nodes ``t_k = k dt`` (states at ``k = 0..N``,
    accelerations, inputs and CoP over the intervals ``k = 0..N-1``). The inputs and the CoP are those of the
    QP's linearised model. ``slack`` gives, per family (``cop_m``: CoP beyond the margin-reduced support, m;
    ``capture_m``: final capture point outside it, m; ``reach``: k or rad beyond the reach ranges), how much the
    plan needed.
    """

    strategy: str
    status: str
    slack: Mapping[str, float]
    solve_time_s: float
    iterations: int
    _problem: CondensedProblem
    _nominal_q: np.ndarray
    _x0: np.ndarray
    _accelerations: np.ndarray  # (N, n_free)

    @property
    def dt_s(self) -> float:
        return self._problem.dt_s

    @cached_property
    def time_s(self) -> np.ndarray:
        return self._problem.dt_s * np.arange(self._problem.steps + 1)

    @cached_property
    def _free_states(self) -> np.ndarray:
        problem = self._problem
        n = problem.n_free
        states = problem.phi @ self._x0 + problem.psi @ self._accelerations.ravel()
        return np.vstack([self._x0, states.reshape(problem.steps, 2 * n)])

    @cached_property
    def q(self) -> np.ndarray:
        """Predicted coordinates ``(θ1, θ2, d1, d2)`` at the nodes, (N+1, 4)."""
        n = self._problem.n_free
        return self._nominal_q + self._free_states[:, :n] @ self._problem.selection.T

    @cached_property
    def dq(self) -> np.ndarray:
        n = self._problem.n_free
        return self._free_states[:, n:] @ self._problem.selection.T

    @cached_property
    def ddq(self) -> np.ndarray:
        """Planned accelerations over the intervals, (N, 4)."""
        return self._accelerations @ self._problem.selection.T

    @cached_property
    def inputs(self) -> np.ndarray:
        """Planned inputs ``(τ1, τ2, f1, f2)`` over the intervals (N m, N m, N, N), (N, 4)."""
        problem = self._problem
        n = problem.n_free
        deviations = self._free_states[:-1, :n]
        return (problem.input_constant + deviations @ problem.input_from_state.T
                + self._accelerations @ problem.input_from_acceleration.T)  # fmt: skip

    @cached_property
    def cop_m(self) -> np.ndarray:
        """Predicted centre of pressure over the intervals (m, relative to the ankle point), (N,)."""
        problem = self._problem
        n = problem.n_free
        return (problem.cop_constant + self._free_states[:-1, :n] @ problem.cop_from_state
                + self._accelerations @ problem.cop_from_acceleration)  # fmt: skip

    @property
    def first_acceleration(self) -> np.ndarray:
        """Accelerations ``q̈`` to apply now (4,)."""
        return self._problem.selection @ self._accelerations[0]

    def reference(self, after_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned ``(q, q̇)`` ``after_s`` seconds from now (within the first interval: constant acceleration)."""
        after_s = min(max(after_s, 0.0), self.dt_s)
        # From the plan's initial state alone: the robot loop asks for this every tick, the whole trajectory
        # (``q``, ``dq``) seldom.
        problem = self._problem
        n = problem.n_free
        selection = problem.selection
        q0, dq0, a0 = self._nominal_q + selection @ self._x0[:n], selection @ self._x0[n:], self.first_acceleration
        return q0 + dq0 * after_s + 0.5 * a0 * after_s**2, dq0 + a0 * after_s

    @property
    def max_slack(self) -> float:
        return max(self.slack.values())

    def shifted_nodes(self, elapsed_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan's ``(q, q̇, q̈)`` at nodes ``1..N-1`` of a horizon starting ``elapsed_s`` later, (N-1, 4) each."""
        q, dq, ddq = self._shifted_states(elapsed_s)
        return q.T, dq.T, ddq.T

    @cached_property
    def _plan_vector(self) -> np.ndarray:
        """The plan as the QP's ``[x_0; a]``, which :meth:`CondensedProblem.shifted_node_map` maps."""
        return np.concatenate([self._x0, self._accelerations.ravel()])

    def _shifted_states(self, elapsed_s: float) -> np.ndarray:
        """:meth:`shifted_nodes` as one (3, 4, N-1) array, nodes in columns."""
        problem = self._problem
        states = (problem.shifted_node_map(elapsed_s) @ self._plan_vector).reshape(3, 4, problem.steps - 1)
        states[0] += self._nominal_q[:, None]
        return states


class PlanarMPC:
    """The balance MPC of one plane.

    Args:
        params: Pendulum parameters of the plane.
        limits: CoP, torque, force and reach limits.
        nominal_q: The standing pendulum ``(θ1, θ2, d1, d2)`` the plan returns to, and about which the
            constraints are linearised.
        strategy: ``"ankle"``, ``"hip"`` or ``"full"``.
        horizon_s, dt_s: Horizon and interval length (s); the horizon is a whole number of intervals.
        weights: Cost weights.
        cop_margin_m: Distance kept from the support's edges (m).
        reach_margin: Distance kept from the reach ranges' ends (rad for the lean and the hip angle, k for the mass
            positions; less where the standing posture is nearer to an end): the plan meets the ranges at its nodes,
            and the motion between nodes may pass them by a little.
        control_period_s: How often :meth:`control` is called (s), for its disturbance observer.
        push_duration_s: How long (s) a push lasts from its start, as far as :meth:`control` predicts: a push its
            observer detects is expected to go on at the estimated force until then (the benchmark protocol's
            pushes last 0.1 s). ``None``: every push is expected to stop now. Either way the plan is redone at
            every call from the push then observed.
        relinearise: After the QP about standing, linearise the dynamics rows about its plan (values and slopes)
            and solve again (a step of sequential quadratic programming): about twice the solve time at the same
            intervals, for plans that stay right far from standing (large hip angles). The ``hip`` and ``ankle``
            QPs then also keep the forces that hold their masses within their ranges: a hip swung back fast pulls
            G1's upper mass outward harder than its force (>= 0) can hold. About standing those rows are wrong where
            they would bind (the centrifugal force has no slope at rest) and cost TALOS's forward hip recovery a
            third.
        backend: ``"proxsuite"`` (warm-started dense workspace), ``"proxsuite-cold"``, or a qpsolvers solver
            (``"daqp"``, ``"quadprog"``, ``"osqp"``).
        friction_coefficient: With a value μ, the plan's horizontal ground reaction stays within μ times the vertical
            one at every interval (the friction the feet can pass along the plane's axis); none when ``None``.
    """

    def __new__(cls, *args, nonlinear: bool = False, **options):
        # ``nonlinear=True`` builds the nonlinear MPC instead, a drop-in with the same solve and control.
        if nonlinear:
            from .nonlinear import NonlinearMPC

            return NonlinearMPC(*args, **options)
        return super().__new__(cls)

    def __init__(
        self,
        params: PendulumParameters,
        limits: PlanarLimits,
        nominal_q,
        strategy: str = "full",
        horizon_s: float = 1.0,
        dt_s: float = 0.1,
        weights: MPCWeights | None = None,
        cop_margin_m: float = 0.003,
        reach_margin: float = 0.0,
        backend: str = "proxsuite",
        control_period_s: float = 0.01,
        push_duration_s: float | None = None,
        relinearise: bool = False,
        friction_coefficient: float | None = None,
        nonlinear: bool = False,
    ):
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
        if backend not in BACKENDS:
            raise ValueError(f"unknown QP backend {backend!r}: use one of {', '.join(BACKENDS)}")
        self.strategy = strategy
        self.pendulum = ReconfigurablePendulum(params)
        self.limits = limits
        self.nominal_q = np.array(nominal_q, dtype=float)
        self.weights = weights or MPCWeights()
        self.problem = build_problem(
            self.pendulum, limits, self.nominal_q, strategy, horizon_s, dt_s, self.weights, cop_margin_m, reach_margin,
            hold_force_rows=bool(relinearise), friction_coefficient=friction_coefficient,
        )
        self.backend_name = backend
        self._backend = make_backend(self.problem, backend)
        self._previous: PlanarPlan | None = None
        # Whether the last solve made _previous (it is then one replanning period old, as its shift assumes).
        self._previous_is_fresh = False
        self.observer = DisturbanceObserver(self.pendulum, control_period_s)
        self.replan_period_s = control_period_s
        if push_duration_s is not None and not push_duration_s >= 0.0:
            raise ValueError(f"push_duration_s = {push_duration_s} must be >= 0 s, or None for pushes that stop now")
        self.push_duration_s = push_duration_s
        self.relinearise = bool(relinearise)
        # The constraint matrix, whose first-interval rows each solve re-evaluates at the actual state.
        self._constraints = self.problem.constraints.copy()
        # The relinearised QP's: every dynamics row is rewritten at each solve, the other rows never change.
        self._relinearised_constraints = self.problem.constraints.copy() if relinearise else None

    def solve(
        self, q, dq, external_force_n: float = 0.0, servo_acceleration=None, push_ahead_s: float = 0.0,
        push_height_m: float | None = None,
    ) -> PlanarPlan:
        """Plan from the current pendulum state ``(q, q̇)``; never raises on a bad numeric state.

        ``external_force_n`` is a horizontal force (N) known to act on the body now, ``push_height_m`` above the
        pivot (the CoM's height when ``None``; e.g. estimated by :class:`DisturbanceObserver`, or by the robot's
        :class:`~dipmpc.wholebody.observer.ExternalWrenchObserver`), and expected to go on for ``push_ahead_s`` (s);
        ``servo_acceleration`` (4,) are accelerations a lower-level servo adds to the plan's now
        (:meth:`servo_acceleration`). The plan accounts for both.
        """
        start = time.perf_counter()
        problem = self.problem
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (4,) or dq.shape != (4,):
            raise ValueError(f"q and dq must have shape (4,), got {q.shape} and {dq.shape}")
        force = float(external_force_n) if math.isfinite(external_force_n) else 0.0
        if push_height_m is not None and not math.isfinite(push_height_m):
            force, push_height_m = 0.0, None
        if servo_acceleration is not None:
            servo_acceleration = np.asarray(servo_acceleration, dtype=float)
            if not np.isfinite(servo_acceleration).all():
                servo_acceleration = None
        previous = self._previous
        push_ahead_s = push_ahead_s if force else 0.0
        follow = previous is not None and self.predict_along_previous_plan and self._previous_is_fresh
        terms = problem.qp_terms(
            self.pendulum, q, dq, servo_acceleration, previous._plan_vector if follow else None,
            self.replan_period_s, self._constraints, force,
            previous.first_acceleration if previous is not None else None, push_ahead_s, push_height_m,
        )  # fmt: skip
        if terms is None:
            self._previous_is_fresh = False
            return self._fallback(np.zeros(2 * problem.n_free), PlanStatus.INVALID_STATE, _zero_slack(), start, 0)
        x0, gradient, lower, upper, stop = terms
        solution, iterations = self._backend.solve(gradient, self._constraints, lower, upper)
        if solution is None or not np.isfinite(solution).all():
            # The next solves linearise about standing instead of along the last plan: that plan is older than the
            # replanning period its shift assumes, and a plan past its reach (a hip folded beyond its range) makes
            # rows of ~1e11 along it, on which every later solve fails too (TALOS pushed 28 N s forward fell so).
            self._previous_is_fresh = False
            return self._fallback(x0, PlanStatus.FAILED, _zero_slack(), start, iterations)
        n_acc = problem.steps * problem.n_free
        if self.relinearise:
            constraints = self._relinearised_constraints
            problem.relinearised_rows(self.pendulum, x0, solution[:n_acc], q, servo_acceleration, constraints, lower,
                                      upper, stop, force, push_ahead_s, push_height_m)  # fmt: skip
            relinearised, more = self._backend.solve(gradient, constraints, lower, upper)
            iterations += more
            # Should the second QP fail, the first plan stands: it is sound about standing.
            if relinearised is not None and np.isfinite(relinearised).all():
                solution = relinearised
        slack = {name: max(0.0, float(solution[column])) for name, column in problem.slack_columns.items()}
        status = PlanStatus.SLACK if max(slack.values()) > SLACK_TOLERANCE else PlanStatus.OPTIMAL
        plan = PlanarPlan(
            self.strategy, status, slack, time.perf_counter() - start, iterations, problem, self.nominal_q, x0,
            solution[:n_acc].reshape(problem.steps, problem.n_free),
        )  # fmt: skip
        self._previous, self._previous_is_fresh = plan, True
        return plan

    def warm_up(self, q, dq) -> None:
        """Solve at ``(q, q̇)`` (a standing state) and keep only the QP workspace's solution, from which the next
        solve then starts: the first plan after a cold start takes tens of iterations (TALOS's sagittal plane: 54,
        about 5 ms), one warm-started near standing a few. Nothing else of these solves is kept. Solved twice, the
        second along the first's plan as later solves go, so that a forked worker has written what both kinds of
        solve write."""
        for _ in range(2):
            self.solve(q, dq)
        self._previous, self._previous_is_fresh = None, False

    def _fallback(self, x0, status, slack, start, iterations) -> PlanarPlan:
        """When no plan can be computed: keep the previous plan's accelerations (none before the first plan)."""
        problem = self.problem
        if self._previous is not None:
            accelerations = self._previous._accelerations
        else:
            accelerations = np.zeros((problem.steps, problem.n_free))
        return PlanarPlan(
            self.strategy, status, slack, time.perf_counter() - start, iterations, problem, self.nominal_q, x0,
            accelerations,
        )  # fmt: skip

    def control(self, q, dq) -> np.ndarray:
        """Plan, then return the inputs ``u = (τ1, τ2, f1, f2)`` that realise it on the nonlinear pendulum.

        A :class:`DisturbanceObserver` estimates the external push, its force and its height, from the last
        control period; the plan expects it there. The commanded accelerations are the plan's first ones plus a
        stiff PD pulling the state onto the plan's subspace (the coordinates the strategy freezes, which a push may
        have moved), turned into inputs by the nonlinear inverse dynamics at the actual state.
        """
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            # Nothing sensible to realise: the inputs that hold the standing pendulum still.
            self.solve(q, dq)
            return self.pendulum.inverse_dynamics(self.nominal_q, np.zeros(4), np.zeros(4))
        force = self.observer.update(q, dq)
        servo = self.servo_acceleration(q, dq)
        ahead = 0.0
        if force and self.push_duration_s is not None:
            ahead = max(0.0, self.push_duration_s - self.observer.push_age_s)
        height = self.observer.push_height_m
        plan = self.solve(q, dq, force, servo, ahead, height if force else None)
        command = plan.first_acceleration + servo
        push = self.pendulum.push_forces(q, force, height) if force else None
        inputs = self.pendulum.inverse_dynamics(q, dq, command, push)
        self.observer.applied(inputs)
        return inputs

    # Evaluate the later intervals' constraints along the previous plan (see CondensedProblem.qp_terms).
    predict_along_previous_plan = True

    # Gains (1/s², 1/s) of the servo that holds the frozen coordinates: 10 Hz, critically damped.
    frozen_gains = ((2 * np.pi * 10.0) ** 2, 2 * 2 * np.pi * 10.0)

    def servo_acceleration(self, q, dq) -> np.ndarray:
        """Accelerations (4,) of the servo that pulls the state back onto the strategy's free subspace."""
        problem = self.problem
        deviation = q - self.nominal_q
        on_plan_q = self.nominal_q + problem.selection @ (problem.projection @ deviation)
        on_plan_dq = problem.selection @ (problem.projection @ dq)
        stiffness, damping = self.frozen_gains
        return stiffness * (on_plan_q - q) + damping * (on_plan_dq - dq)


class DisturbanceObserver:
    """Estimate a horizontal push on the pendulum, its force and its height, from how its motion departs from the
    model.

    Between two calls the inputs were constant; the generalised force the model cannot explain,
    ``f = M q̈ + b - S u`` with ``q̈`` the finite difference of the rates, is a horizontal force's. Above rod 1's top
    (the hip) a force ``F`` at height ``h`` above the pivot gives ``f_θ1 = F l1 cos θ1`` and
    ``f_θ2 = F (h - l1 cos θ1)``, so both are read off: ``F = f_θ1 / (l1 cos θ1)``, ``F h = f_θ1 + f_θ2``; the push
    counts as above the hip when ``f_θ2`` carries at least ``upper_rod_share`` of the moment. Otherwise (on rod 1 a
    force shows its moment about the pivot only) the force is taken at the CoM's height, by least squares. Estimates below ``threshold_n``
    count as none (model noise). ``push_age_s`` is how long (s) the push estimated now has been going on: it began
    during the period before it was first seen; ``push_height_m`` is its height above the pivot (m; the CoM's when
    there is none).
    """

    def __init__(self, pendulum: ReconfigurablePendulum, period_s: float, threshold_n: float = 5.0,
                 upper_rod_share: float = 0.05):  # fmt: skip
        self.pendulum = pendulum
        self.period_s = period_s
        self.threshold_n = threshold_n
        self.upper_rod_share = upper_rod_share
        self._previous: tuple[np.ndarray, np.ndarray] | None = None
        self._inputs: np.ndarray | None = None
        self.push_age_s = 0.0
        self.push_height_m = math.nan

    def reset(self) -> None:
        self._previous, self._inputs = None, None
        self.push_age_s = 0.0
        self.push_height_m = math.nan

    def update(self, q: np.ndarray, dq: np.ndarray) -> float:
        """The force (N) acting now, estimated from the state change since the last call (its height in
        :attr:`push_height_m`)."""
        force, height = 0.0, math.nan
        if self._previous is not None and self._inputs is not None:
            q_before, dq_before = self._previous
            ddq = (dq - dq_before) / self.period_s
            middle_q, middle_dq = 0.5 * (q + q_before), 0.5 * (dq + dq_before)
            pendulum = self.pendulum
            unexplained = (pendulum.mass_matrix(middle_q) @ ddq + pendulum.bias(middle_q, middle_dq)
                           - ACTUATION @ self._inputs)  # fmt: skip
            lower, upper = float(unexplained[0]), float(unexplained[1])
            moment = lower + upper
            hip_height = pendulum.params.l1_m * math.cos(middle_q[0])
            if lower * upper > 0.0 and upper / moment >= self.upper_rod_share and hip_height > 0.0:
                estimate = lower / hip_height
                height = moment / estimate
            else:
                # Nothing above the hip to tell force from height: the force at the CoM's height, least squares.
                height = float(pendulum.com(middle_q)[1])
                direction = pendulum.push_forces(middle_q, 1.0, height)
                estimate = float(direction @ unexplained / (direction @ direction))
            if abs(estimate) > self.threshold_n and math.isfinite(estimate) and math.isfinite(height):
                force = estimate
        self.push_age_s = self.push_age_s + self.period_s if force else 0.0
        self.push_height_m = height if force else float(self.pendulum.com(q)[1])
        self._previous = (q.copy(), dq.copy())
        return force

    def applied(self, inputs: np.ndarray) -> None:
        """Record the inputs held until the next :meth:`update`."""
        self._inputs = np.array(inputs, dtype=float)


@dataclass(frozen=True)
class ObservedPush:
    """A horizontal push on one plane's pendulum, as an observer sees it now.

    Attributes:
        force_n: The force along the plane's horizontal axis (N).
        height_m: The height of its line of action above the pendulum's pivot, the ankle point (m).
        ahead_s: How much longer (s) it is expected to go on (0: it may stop now).
    """

    force_n: float
    height_m: float
    ahead_s: float = 0.0


@dataclass(frozen=True)
class Plan:
    """Plans of both planes."""

    planes: Mapping[str, PlanarPlan]

    @property
    def sagittal(self) -> PlanarPlan:
        return self.planes["sagittal"]

    @property
    def frontal(self) -> PlanarPlan:
        return self.planes["frontal"]

    @cached_property
    def status(self) -> str:
        """The worst of the planes' statuses."""
        return max((p.status for p in self.planes.values()), key=PlanStatus.ORDER.index)

    @property
    def solve_time_s(self) -> float:
        return sum(p.solve_time_s for p in self.planes.values())

    @property
    def slack(self) -> dict[str, dict[str, float]]:
        return {name: dict(plan.slack) for name, plan in self.planes.items()}


class BalanceMPC:
    """The balance MPC of a humanoid: one :class:`PlanarMPC` per plane.

    Args:
        params: Pendulum parameters per plane (``{"sagittal": ..., "frontal": ...}``).
        strategy: ``"ankle"``, ``"hip"`` or ``"full"`` (see :func:`plane_strategies` for each plane's).
        horizon_s, dt_s: Horizon and interval (s).
        limits: Limits per plane.
        nominal: Standing pendulum coordinates per plane; defaults to upright with the masses mid-range.
        planes: Which planes to control.
        **options: ``weights``, ``cop_margin_m``, ``reach_margin``, ``backend``, ``relinearise`` (see
            :class:`PlanarMPC`).

    Use :meth:`for_robot` to take all of these from a :class:`~dipmpc.humanoid.Humanoid`.
    """

    def __init__(
        self,
        params: Mapping[str, PendulumParameters],
        strategy: str = "full",
        horizon_s: float = 1.0,
        dt_s: float = 0.1,
        limits: Mapping[str, PlanarLimits] | None = None,
        nominal: Mapping[str, np.ndarray] | None = None,
        planes: tuple[str, ...] = PLANES,
        **options,
    ):
        unknown = set(planes) - set(PLANES)
        if unknown:
            raise ValueError(f"unknown planes {sorted(unknown)}: use 'sagittal' and/or 'frontal'")
        if limits is None:
            raise ValueError("BalanceMPC needs limits per plane; BalanceMPC.for_robot(robot) takes them from a robot")
        self.strategy = strategy
        strategies = plane_strategies(strategy)
        self.mpcs = {}
        for plane in planes:
            plane_limits = limits[plane]
            q_star = nominal[plane] if nominal is not None else _upright(params[plane], plane_limits)
            self.mpcs[plane] = PlanarMPC(
                params[plane], plane_limits, q_star, strategies[plane], horizon_s, dt_s, **options
            )

    @classmethod
    def for_robot(cls, robot, strategy: str = "full", **options) -> "BalanceMPC":
        """The MPC of ``robot`` (a :class:`~dipmpc.humanoid.Humanoid`) about its standing posture."""
        standing = robot.pendulum_state(robot.q_standing)
        return cls(
            robot.pendulum_parameters,
            strategy=strategy,
            limits={plane: planar_limits(robot, plane) for plane in PLANES},
            nominal={plane: standing.plane(plane).q for plane in PLANES},
            **options,
        )

    def solve(
        self, state: PendulumState | Mapping[str, tuple], pushes: Mapping[str, ObservedPush] | None = None
    ) -> Plan:
        """Plan every plane from a :class:`~dipmpc.mapping.PendulumState` or ``{plane: (q, dq)}``, knowing of the
        pushes in ``pushes`` (by plane; none by default)."""
        plans = {}
        for plane, mpc in self.mpcs.items():
            if isinstance(state, PendulumState):
                planar = state.plane(plane)
                q, dq = planar.q, planar.dq
            else:
                q, dq = state[plane]
            push = pushes.get(plane) if pushes else None
            if push is None:
                plans[plane] = mpc.solve(q, dq)
            else:
                plans[plane] = mpc.solve(q, dq, push.force_n, None, push.ahead_s, push.height_m)
        return Plan(plans)

    def warm_up(self, state: PendulumState) -> None:
        """:meth:`PlanarMPC.warm_up` every plane at ``state``: the next plan then costs what later ones do."""
        for plane, mpc in self.mpcs.items():
            planar = state.plane(plane)
            mpc.warm_up(planar.q, planar.dq)


def _zero_slack() -> dict[str, float]:
    return {name: 0.0 for name in SLACKS}


def plane_strategies(strategy: str) -> dict[str, str]:
    """The strategy of each plane's MPC for a robot strategy.

    The mass positions ``d1``, ``d2`` of the two planes are nearly the same physical quantity (the sub-CoMs'
    heights above the ankle and hip): two MPCs moving them independently would fight over the robot's height.
    Under ``full`` they are therefore planned in the sagittal plane only, and the frontal plane uses its leans
    (``hip``); the other strategies are the same in both planes.
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
    return {"sagittal": strategy, "frontal": "hip" if strategy == "full" else strategy}


def _upright(params: PendulumParameters, limits: PlanarLimits) -> np.ndarray:
    k1, k2 = limits.reach.k1, limits.reach.k2
    return np.array([0.0, 0.0, 0.5 * (k1[0] + k1[1]) * params.l1_m, 0.5 * (k2[0] + k2[1]) * params.l2_m])


__all__ = [
    "BACKENDS", "BalanceMPC", "CONFIGURATIONS", "DisturbanceObserver", "MPCWeights", "ObservedPush", "plane_strategies", "PLANES", "Plan", "PlanStatus", "PlanarMPC", "PlanarPlan", "STRATEGIES",
]  # fmt: skip
