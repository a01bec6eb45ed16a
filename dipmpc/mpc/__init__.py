"""Balance MPC: a QP per tick that plans the pendulum's leans and mass shifts (DESIGN §2).

:class:`PlanarMPC` plans one plane; :class:`BalanceMPC` runs one per plane (sagittal and frontal are
independent in the model). Strategies are the same QP with coordinates frozen: ``ankle`` (the rods turn
together and the masses stay: the linear/ankle inverted pendulum), ``hip`` (both leans free: the classic double
inverted pendulum) and ``full`` (leans and mass positions free: the reconfigurable pendulum).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import Mapping

import numpy as np

from ..limits import PlanarLimits, planar_limits
from ..mapping import PendulumState
from ..pendulum import PendulumParameters, ReconfigurablePendulum
from .problem import SLACKS, STRATEGIES, CondensedProblem, MPCWeights, build_problem
from .solvers import BACKENDS, make_backend

PLANES = ("sagittal", "frontal")
# Slack below this counts as none (m of CoP, or k / rad for the reach).
SLACK_TOLERANCE = 1e-5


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
        q0, dq0, a0 = self.q[0], self.dq[0], self.first_acceleration
        return q0 + dq0 * after_s + 0.5 * a0 * after_s**2, dq0 + a0 * after_s

    @property
    def max_slack(self) -> float:
        return max(self.slack.values())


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
        backend: ``"proxsuite"`` (warm-started dense workspace), ``"proxsuite-cold"``, or a qpsolvers solver
            (``"daqp"``, ``"quadprog"``, ``"osqp"``).
    """

    def __init__(
        self,
        params: PendulumParameters,
        limits: PlanarLimits,
        nominal_q,
        strategy: str = "full",
        horizon_s: float = 1.0,
        dt_s: float = 0.1,
        weights: MPCWeights | None = None,
        cop_margin_m: float = 0.01,
        backend: str = "proxsuite",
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
            self.pendulum, limits, self.nominal_q, strategy, horizon_s, dt_s, self.weights, cop_margin_m
        )
        self.backend_name = backend
        self._backend = make_backend(self.problem, backend)
        self._previous: PlanarPlan | None = None

    def solve(self, q, dq) -> PlanarPlan:
        """Plan from the current pendulum state ``(q, q̇)``; never raises on a bad numeric state."""
        start = time.perf_counter()
        problem = self.problem
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (4,) or dq.shape != (4,):
            raise ValueError(f"q and dq must have shape (4,), got {q.shape} and {dq.shape}")
        x0 = np.concatenate([problem.projection @ (q - self.nominal_q), problem.projection @ dq])
        zero_slack = {name: 0.0 for name in SLACKS}
        if not np.all(np.isfinite(x0)):
            return self._fallback(np.zeros_like(x0), PlanStatus.INVALID_STATE, zero_slack, start, 0)
        gradient = problem.gradient_from_state @ x0 + problem.gradient_constant
        shift = problem.bounds_from_state @ x0
        rows, corrections = problem.current_corrections(self.pendulum, q, dq, x0[: problem.n_free])
        shift[rows] += corrections
        solution, iterations = self._backend.solve(
            gradient, problem.lower_constant - shift, problem.upper_constant - shift
        )
        if solution is None or not np.all(np.isfinite(solution)):
            return self._fallback(x0, PlanStatus.FAILED, zero_slack, start, iterations)
        n_acc = problem.steps * problem.n_free
        slack = {name: max(0.0, float(solution[column])) for name, column in problem.slack_columns.items()}
        status = PlanStatus.SLACK if max(slack.values()) > SLACK_TOLERANCE else PlanStatus.OPTIMAL
        plan = PlanarPlan(
            self.strategy, status, slack, time.perf_counter() - start, iterations, problem, self.nominal_q, x0,
            solution[:n_acc].reshape(problem.steps, problem.n_free),
        )  # fmt: skip
        self._previous = plan
        return plan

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

        The commanded accelerations are the plan's first ones plus a stiff PD pulling the state onto the plan's
        subspace (the coordinates the strategy freezes, which a push may have moved), turned into inputs by
        the nonlinear inverse dynamics at the actual state.
        """
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        plan = self.solve(q, dq)
        stiffness, damping = self.frozen_gains
        command = plan.first_acceleration + stiffness * (plan.q[0] - q) + damping * (plan.dq[0] - dq)
        return self.pendulum.inverse_dynamics(q, dq, command)

    # Gains (1/s², 1/s) of the servo that holds the frozen coordinates: 10 Hz, critically damped.
    frozen_gains = ((2 * np.pi * 10.0) ** 2, 2 * 2 * np.pi * 10.0)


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

    @property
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
        strategy: ``"ankle"``, ``"hip"`` or ``"full"``.
        horizon_s, dt_s: Horizon and interval (s).
        limits: Limits per plane.
        nominal: Standing pendulum coordinates per plane; defaults to upright with the masses mid-range.
        planes: Which planes to control.
        **options: ``weights``, ``cop_margin_m``, ``backend`` (see :class:`PlanarMPC`).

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
        self.mpcs = {}
        for plane in planes:
            plane_limits = limits[plane]
            q_star = nominal[plane] if nominal is not None else _upright(params[plane], plane_limits)
            self.mpcs[plane] = PlanarMPC(params[plane], plane_limits, q_star, strategy, horizon_s, dt_s, **options)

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

    def solve(self, state: PendulumState | Mapping[str, tuple]) -> Plan:
        """Plan every plane from a :class:`~dipmpc.mapping.PendulumState` or ``{plane: (q, dq)}``."""
        plans = {}
        for plane, mpc in self.mpcs.items():
            if isinstance(state, PendulumState):
                planar = state.plane(plane)
                q, dq = planar.q, planar.dq
            else:
                q, dq = state[plane]
            plans[plane] = mpc.solve(q, dq)
        return Plan(plans)


def _upright(params: PendulumParameters, limits: PlanarLimits) -> np.ndarray:
    k1, k2 = limits.reach.k1, limits.reach.k2
    return np.array([0.0, 0.0, 0.5 * (k1[0] + k1[1]) * params.l1_m, 0.5 * (k2[0] + k2[1]) * params.l2_m])


__all__ = [
    "BACKENDS", "BalanceMPC", "MPCWeights", "PLANES", "Plan", "PlanStatus", "PlanarMPC", "PlanarPlan", "STRATEGIES",
]  # fmt: skip
