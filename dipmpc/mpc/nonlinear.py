r"""The nonlinear balance MPC: multiple shooting of the exact pendulum, solved by real-time sequential QP.

Decision variables are the free coordinates' accelerations, constant over each interval; the nodes' states follow
them exactly (a double integrator, which is the pendulum's own kinematics: the model is fully actuated, so any motion
is the pendulum's under the inputs its inverse dynamics give). What the condensed QP about standing linearises, the
inputs and the centre of pressure those motions need, is here evaluated on the exact dynamics at both ends of every
interval, with the push expected there:

.. math::

    \min_a \; \tfrac12 X^T Q X + \tfrac12 a^T R a \quad \text{s.t.} \quad
    g_i(x_k, a_k) \ge 0 \text{ at } t_k \text{ and } t_{k+1}, \quad
    \text{reach}(x_{k+1}) \ge 0, \quad \text{capture}(x_N) \ge 0,

with :math:`X = \Phi x_0 + \Psi a` the nodes' states. The rows :math:`g_i` are the CoP inside the support, the
ground pushing, friction :math:`|R_h| \le \mu R_z`, the ankle and hip torques and the mass-shift forces. Each
solve takes a few Gauss-Newton SQP steps from the previous plan moved on by the elapsed time: the rows and their
exact slopes in the accelerations (:mod:`dipmpc.mpc.nonlinear_kernels`), one ProxQP solve, a line search on an
exact penalty. Rows give way only through slack variables, one per interval (and one for the interval that starts
now, one for the reach ranges, one for the final capture point), penalised hard enough that they are used only when
nothing else works.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property
from typing import Mapping

import numpy as np
import scipy.linalg

from ..limits import PlanarLimits
from ..pendulum import ACTUATION_INVERSE, PendulumParameters, ReconfigurablePendulum
from . import SLACK_TOLERANCE, DisturbanceObserver, PlanarMPC, PlanStatus, nonlinear_kernels
from .problem import _SELECTIONS, STRATEGIES, MPCWeights

_INFINITY = 1e20
# The condensed MPC's weights but two hundred times its acceleration weight: the plans' accelerations are the SQP's
# variables, and without it its steps swing between bang-bang extremes the rows' linearisation does not hold for
# (docs/nonlinear_mpc.md: on the template, `full` recovers 5-20 % larger pushes at 1 or 2 than at 1e-2).
NONLINEAR_WEIGHTS = MPCWeights(acceleration=2.0)
# An input row's unit (N m or N): the slack tolerance (1e-4) of a plan's rows is then 1e-3 N m of torque, the
# condensed MPC's accuracy on its hard input rows.
_INPUT_ROW_UNIT = 10.0
# How much of the CoP margin the first interval may spend should a push stop before the next plan (as the condensed
# MPC's, see build_nonlinear_problem).
_PUSH_STOP_MARGIN_SHARE = 0.8
# The deceleration (in g) a mass moving towards the end of its range counts on to stop (see build_nonlinear_problem).
_MASS_BRAKING_G = 0.5
# Slack families reported by a plan, as for the condensed MPC (:data:`dipmpc.mpc.problem.SLACKS`): the rows of the
# interval that starts now, the other intervals' point rows, the final capture point, the reach ranges, and the
# friction rows at every point (per unit of weight; they give way through their point's slack).
SLACKS = ("cop_now_m", "cop_m", "capture_m", "reach", "friction")
_FRICTION_FAMILY = SLACKS.index("friction")


@dataclass(frozen=True)
class NonlinearProblem:
    """What one plane's nonlinear MPC evaluates: the grid, the rows and the cost (built once).

    Row order over the horizon, every row read as ``value >= 0``: per interval ``k``, the point rows at its start,
    then at its end (:attr:`point_rows` each), then the reach rows halfway through it and at its end; last the final
    node's two capture rows.
    Units: the CoP rows in metres of CoP where the reaction is the weight, the
    vertical-reaction and friction rows in the foot's half-length per weight, the input rows per 10 N m (or N), the
    reach rows in rad or k, the capture rows in metres.
    """

    times_s: np.ndarray  # (N+1,) node times
    selection: np.ndarray  # (4 x n)
    projection: np.ndarray  # (n x 4)
    nominal_q: np.ndarray
    row_matrix: np.ndarray  # (r x 6) point rows on the dynamics
    row_constant: np.ndarray  # (r,)
    point_row_kinds: tuple[str, ...]
    reach_matrix: np.ndarray  # (r_reach x n)
    reach_constant: np.ndarray
    reach_brake: np.ndarray  # (r_reach,) braking distance per squared rate towards the row's bound (mass rows)
    capture_low_m: float
    capture_high_m: float
    hessian: np.ndarray  # accelerations block
    gradient_from_state: np.ndarray  # (N n x 2 n)
    slack_of_row: np.ndarray  # (rows,) slack column of each row
    slack_priority: np.ndarray  # (slacks,)
    family_of_row: np.ndarray  # (rows,) index into SLACKS
    family_scale: np.ndarray  # (families,) a family's unit per its rows' unit
    point_tightening_m: np.ndarray  # (2 N,) CoP kept further inside at each interval's start and end
    row_node: np.ndarray  # (rows,) the node whose state each row depends on
    row_interval: np.ndarray  # (rows,) the interval whose accelerations it depends on directly (-1: none)
    stop_matrix: np.ndarray  # (2 x 6) the CoP rows now should the push stop, on the dynamics
    stop_constant: np.ndarray
    always_rows: np.ndarray  # the rows the QP always holds: those of what is applied now

    @property
    def steps(self) -> int:
        return self.times_s.size - 1

    @property
    def n_free(self) -> int:
        return self.selection.shape[1]

    @property
    def dt_s(self) -> float:
        """The first interval (s): the plan's accelerations hold until its end."""
        return float(self.times_s[1] - self.times_s[0])

    @property
    def point_rows(self) -> int:
        return self.row_matrix.shape[0]

    @property
    def n_rows(self) -> int:
        return self.slack_of_row.size

    @property
    def n_slacks(self) -> int:
        return self.slack_priority.size

    @property
    def n_accelerations(self) -> int:
        return self.steps * self.n_free


def build_nonlinear_problem(
    pendulum: ReconfigurablePendulum,
    limits: PlanarLimits,
    nominal_q: np.ndarray,
    strategy: str,
    intervals_s: np.ndarray,
    weights: MPCWeights,
    cop_margin_m: float,
    reach_margin: float,
    friction_coefficient: float | None,
    least_vertical_share: float,
    later_cop_margin_m: float | None,
    tightening_time_s: float,
) -> NonlinearProblem:
    """The rows and the cost of ``strategy``'s nonlinear MPC over the intervals ``intervals_s`` (s), about the
    standing pendulum ``nominal_q`` (arguments as for :class:`NonlinearMPC`)."""
    params = pendulum.params
    selection = _SELECTIONS[strategy]
    n = selection.shape[1]
    q_star = np.asarray(nominal_q, dtype=float)
    mass = pendulum.mass_matrix(q_star)
    projection = np.linalg.solve(selection.T @ mass @ selection, selection.T @ mass)
    intervals = np.asarray(intervals_s, dtype=float)
    times = np.concatenate([[0.0], np.cumsum(intervals)])
    steps = intervals.size
    weight_n = params.total_mass_kg * params.gravity_m_s2
    cop_low, cop_high = limits.with_cop_margin(cop_margin_m).cop_range_m
    half_foot_m = 0.5 * (limits.cop_range_m[1] - limits.cop_range_m[0])
    h = params.ankle_height_m
    # Rows on d = (generalised forces S u (4), reaction beyond the weight (2)); τ1 = d0 + d1, τ2 = d1, f = d2, d3.
    tau1 = ACTUATION_INVERSE[0]
    rows, constants, kinds = [], [], []

    def add(on_dynamics, constant, kind):
        rows.append(np.asarray(on_dynamics, dtype=float))
        constants.append(float(constant))
        kinds.append(kind)

    # CoP p = -(τ1 + h R_h) / R_z inside [low, high]: high R_z + τ1 + h R_h >= 0, -τ1 - h R_h - low R_z >= 0.
    add(np.concatenate([tau1, [h, cop_high]]) / weight_n, cop_high, "cop")
    add(np.concatenate([-tau1, [-h, -cop_low]]) / weight_n, -cop_low, "cop")
    scale = half_foot_m / weight_n
    add([0, 0, 0, 0, 0, scale], (1.0 - least_vertical_share) * half_foot_m, "vertical")
    if friction_coefficient is not None:
        mu = float(friction_coefficient)
        add([0, 0, 0, 0, -scale, mu * scale], mu * half_foot_m, "friction")
        add([0, 0, 0, 0, scale, mu * scale], mu * half_foot_m, "friction")
    input_ranges = [(-limits.ankle_torque_max_nm, limits.ankle_torque_max_nm),
                    (-limits.hip_torque_max_nm, limits.hip_torque_max_nm), limits.force1_range_n,
                    limits.force2_range_n]  # fmt: skip
    for index, (low, high) in enumerate(input_ranges):
        if math.isinf(high):
            continue
        on_input = np.concatenate([ACTUATION_INVERSE[index], [0.0, 0.0]]) / _INPUT_ROW_UNIT
        add(-on_input, high / _INPUT_ROW_UNIT, "input")
        add(on_input, -low / _INPUT_ROW_UNIT, "input")
    row_matrix, row_constant = np.array(rows), np.array(constants)

    reach = limits.reach
    reach_rows, reach_constants, reach_brakes = [], [], []
    for direction, (low, high), rod_m in (
        (np.array([1.0, 0.0, 0.0, 0.0]), reach.theta1_rad, 0.0), (np.array([-1.0, 1.0, 0.0, 0.0]), reach.hip_angle_rad, 0.0),
        (np.array([0.0, 0.0, 1.0 / params.l1_m, 0.0]), reach.k1, params.l1_m),
        (np.array([0.0, 0.0, 0.0, 1.0 / params.l2_m]), reach.k2, params.l2_m),
    ):  # fmt: skip
        on_free = direction @ selection
        if np.abs(on_free).max() < 1e-12:
            continue
        standing = float(direction @ q_star)
        # Never past the standing posture, which some robots stand near a range's end with.
        low, high = min(low + reach_margin, standing), max(high - reach_margin, standing)
        reach_rows += [-on_free, on_free]
        reach_constants += [high - standing, standing - low]
        # A mass must be able to stop before its range's end: moving towards it at k̇ it needs l k̇² / (2 a) more of
        # it, with a the deceleration its force can count on (gravity alone, when it rises: the force only pushes).
        reach_brakes += [rod_m / (2 * _MASS_BRAKING_G * params.gravity_m_s2)] * 2
    reach_matrix, reach_constant = np.array(reach_rows), np.array(reach_constants)

    hessian, gradient_from_state = _cost(params, selection, intervals, weights)

    # Slacks: one per interval for its point rows, one for the point that starts now, one for the reach rows over the
    # whole horizon, one for the final capture point. Leaving a reach range ends the recovery as surely as the CoP
    # leaving the support now, and a slack shared with the later CoP rows (in other units) would let it go loose
    # whenever those give way.
    r, r_reach = row_matrix.shape[0], reach_matrix.shape[0]
    now_slack, reach_slack, capture_slack = steps, steps + 1, steps + 2
    slack_of_row, family_of_row, row_node, row_interval = [], [], [], []
    point_family = np.array([_FRICTION_FAMILY if kind == "friction" else 1 for kind in kinds])
    for k in range(steps):
        slack_of_row += [now_slack if k == 0 else k] * r + [k] * r + [reach_slack] * (2 * r_reach)
        start_family = np.where(point_family == 1, 0, point_family) if k == 0 else point_family
        family_of_row += list(start_family) + list(point_family) + [3] * (2 * r_reach)
        row_node += [k] * r + [k + 1] * r + [k] * r_reach + [k + 1] * r_reach
        row_interval += [k] * (2 * r) + [k] * r_reach + [-1] * r_reach
    slack_of_row += [capture_slack] * 2 + [now_slack] * 2
    family_of_row += [2] * 2 + [0] * 2
    row_node += [steps] * 2 + [0] * 2
    row_interval += [-1] * 2 + [0] * 2
    # The first interval's CoP rows should the push stop now: its inputs hold until the next plan, and without the
    # push they give other accelerations and another ground reaction. For the one period that lasts they may use all
    # but a fifth of the margin (kept for the model's errors along the plan).
    stop_low, stop_high = cop_low - _PUSH_STOP_MARGIN_SHARE * cop_margin_m, cop_high + _PUSH_STOP_MARGIN_SHARE * cop_margin_m
    stop_matrix = np.array([np.concatenate([tau1, [h, stop_high]]), np.concatenate([-tau1, [-h, -stop_low]])]) / weight_n
    stop_constant = np.array([stop_high, -stop_low])
    # The friction rows are in the foot's half-length per weight; their family is reported per weight.
    family_scale = np.ones(len(SLACKS))
    family_scale[_FRICTION_FAMILY] = 1.0 / half_foot_m
    priority = np.ones(steps + 3)
    # What is applied now gives last (beyond the support the foot tips at once), then the reach.
    priority[now_slack], priority[reach_slack] = 100.0, 10.0
    # The CoP rows keep further inside later on (growing to later_cop_margin_m over tightening_time_s): what is
    # applied now may go to the margin, but the plan must not count on the whole foot for the rest of the recovery,
    # which the next plans will find a little different.
    point_times = np.stack([times[:-1], times[1:]], axis=1).ravel()
    extra = 0.0 if later_cop_margin_m is None else max(later_cop_margin_m - cop_margin_m, 0.0)
    tightening = extra * np.minimum(point_times / tightening_time_s, 1.0)
    return NonlinearProblem(
        times_s=times, selection=selection, projection=projection, nominal_q=q_star, row_matrix=row_matrix,
        row_constant=row_constant, point_row_kinds=tuple(kinds), reach_matrix=reach_matrix,
        reach_constant=reach_constant, reach_brake=np.array(reach_brakes), capture_low_m=cop_low, capture_high_m=cop_high, hessian=hessian,
        gradient_from_state=gradient_from_state, slack_of_row=np.array(slack_of_row), slack_priority=priority,
        family_of_row=np.array(family_of_row), family_scale=family_scale, point_tightening_m=tightening, row_node=np.array(row_node),
        row_interval=np.array(row_interval), stop_matrix=stop_matrix, stop_constant=stop_constant,
        always_rows=np.r_[np.arange(row_matrix.shape[0]), len(slack_of_row) - 2, len(slack_of_row) - 1],
    )  # fmt: skip


def _cost(params: PendulumParameters, selection: np.ndarray, intervals: np.ndarray, weights: MPCWeights):
    """The condensed cost's Hessian and gradient map: the condensed MPC's stage weights per 0.1 s of horizon on the
    nodes' deviations and rates and on the accelerations, and the double integrator's LQR value at the end."""
    n = selection.shape[1]
    steps = intervals.size
    deviation = np.zeros((4, 4))
    for direction, weight in ((np.array([1.0, 0, 0, 0]), weights.lean), (np.array([-1.0, 1, 0, 0]), weights.hip),
                              (np.array([0, 0, 1 / params.l1_m, 0]), weights.k),
                              (np.array([0, 0, 0, 1 / params.l2_m]), weights.k)):  # fmt: skip
        deviation += weight * np.outer(direction, direction)
    metric = np.diag([1.0, 1.0, 1 / params.l1_m**2, 1 / params.l2_m**2])
    rate = weights.rate * metric + 0.1 * deviation
    stage = scipy.linalg.block_diag(selection.T @ deviation @ selection, selection.T @ rate @ selection)
    acceleration = weights.acceleration * selection.T @ metric @ selection
    last = intervals[-1]
    a_step = np.block([[np.eye(n), last * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    b_step = np.vstack([0.5 * last**2 * np.eye(n), last * np.eye(n)])
    share = last / 0.1
    terminal = scipy.linalg.solve_discrete_are(a_step, b_step, share * stage, share * acceleration)
    # The nodes' states X_k = Φ_k x0 + Ψ_k a, k = 1..N.
    phi, psi = np.eye(2 * n), np.zeros((2 * n, steps * n))
    hessian = np.zeros((steps * n, steps * n))
    gradient = np.zeros((steps * n, 2 * n))
    for k, dt in enumerate(intervals):
        a_k = np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
        b_k = np.vstack([0.5 * dt**2 * np.eye(n), dt * np.eye(n)])
        phi, psi = a_k @ phi, a_k @ psi
        psi[:, k * n : (k + 1) * n] += b_k
        weight = terminal if k == steps - 1 else (dt / 0.1) * stage
        hessian += psi.T @ weight @ psi
        gradient += psi.T @ weight @ phi
        hessian[k * n : (k + 1) * n, k * n : (k + 1) * n] += (dt / 0.1) * acceleration
    return 0.5 * (hessian + hessian.T), gradient


@dataclass(frozen=True)
class NonlinearPlan:
    """The answer of one plane's nonlinear MPC, with the attributes of :class:`~dipmpc.mpc.PlanarPlan`.

    States are at the nodes ``t_k`` (``k = 0..N``, the intervals need not be equal), accelerations, inputs and CoP
    over the intervals; the inputs and the CoP are the exact pendulum's at each interval's start (the first at the
    actual state), under the push the plan expected there. ``slack`` gives, per family, how far the plan's own rows
    are from holding on the exact pendulum (m of CoP where the reaction is the weight; k or rad for the reach).
    """

    strategy: str
    status: str
    slack: Mapping[str, float]
    solve_time_s: float
    iterations: int
    _problem: NonlinearProblem
    _pendulum: ReconfigurablePendulum
    _x0: np.ndarray
    _accelerations: np.ndarray  # (N, n)
    _now: tuple  # (q, q̇, servo accelerations) the first interval starts from
    _push: tuple  # (height m, point forces (2 N,))

    @property
    def dt_s(self) -> float:
        return self._problem.dt_s

    @property
    def time_s(self) -> np.ndarray:
        return self._problem.times_s

    @cached_property
    def _free_states(self) -> np.ndarray:
        problem = self._problem
        n = problem.n_free
        states = np.empty((problem.steps + 1, 2 * n))
        states[0] = self._x0
        for k, dt in enumerate(np.diff(problem.times_s)):
            z, v, a = states[k, :n], states[k, n:], self._accelerations[k]
            states[k + 1, :n] = z + dt * v + 0.5 * dt**2 * a
            states[k + 1, n:] = v + dt * a
        return states

    @cached_property
    def q(self) -> np.ndarray:
        """Predicted coordinates ``(θ1, θ2, d1, d2)`` at the nodes, (N+1, 4)."""
        n = self._problem.n_free
        return self._problem.nominal_q + self._free_states[:, :n] @ self._problem.selection.T

    @cached_property
    def dq(self) -> np.ndarray:
        n = self._problem.n_free
        return self._free_states[:, n:] @ self._problem.selection.T

    @cached_property
    def ddq(self) -> np.ndarray:
        """Planned accelerations over the intervals, (N, 4)."""
        return self._accelerations @ self._problem.selection.T

    @cached_property
    def _start_dynamics(self) -> np.ndarray:
        """The dynamics (6,) at each interval's start, (N, 6)."""
        params = self._pendulum.params
        height, forces = self._push
        q_now, dq_now, servo = self._now
        out = np.empty((self._problem.steps, 6))
        slopes = np.empty((6, 12))
        for k in range(self._problem.steps):
            if k == 0:
                q, dq, ddq = q_now, dq_now, self.ddq[0] + servo
            else:
                q, dq, ddq = self.q[k], self.dq[k], self.ddq[k]
            nonlinear_kernels.point_dynamics(
                params.m1_kg, params.m2_kg, params.l1_m, params.gravity_m_s2, params.inertia1_kgm2,
                params.inertia2_kgm2, np.ascontiguousarray(q), np.ascontiguousarray(dq), np.ascontiguousarray(ddq),
                height, forces[2 * k], False, out[k], slopes,
            )  # fmt: skip
        return out

    @cached_property
    def inputs(self) -> np.ndarray:
        """Planned inputs ``(τ1, τ2, f1, f2)`` at the intervals' starts (N m, N m, N, N), (N, 4)."""
        return self._start_dynamics[:, :4] @ ACTUATION_INVERSE.T

    @cached_property
    def cop_m(self) -> np.ndarray:
        """Predicted centre of pressure at the intervals' starts (m, relative to the ankle point), (N,)."""
        params = self._pendulum.params
        dynamics = self._start_dynamics
        vertical = dynamics[:, 5] + params.total_mass_kg * params.gravity_m_s2
        return -(self.inputs[:, 0] + params.ankle_height_m * dynamics[:, 4]) / vertical

    @property
    def first_acceleration(self) -> np.ndarray:
        """Accelerations ``q̈`` to apply now (4,)."""
        return self._problem.selection @ self._accelerations[0]

    def reference(self, after_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Planned ``(q, q̇)`` ``after_s`` seconds from now (within the first interval: constant acceleration)."""
        after_s = min(max(after_s, 0.0), self.dt_s)
        problem = self._problem
        n, selection = problem.n_free, problem.selection
        q0, dq0 = problem.nominal_q + selection @ self._x0[:n], selection @ self._x0[n:]
        a0 = self.first_acceleration
        return q0 + dq0 * after_s + 0.5 * a0 * after_s**2, dq0 + a0 * after_s

    @property
    def max_slack(self) -> float:
        return max(self.slack.values())


class NonlinearMPC:
    """The nonlinear balance MPC of one plane (see the module docstring): a drop-in for
    :class:`~dipmpc.mpc.PlanarMPC`, with the same :meth:`solve` and :meth:`control` (which it shares).

    Args:
        params, limits, nominal_q, strategy, cop_margin_m, reach_margin, control_period_s, push_duration_s: As for
            :class:`~dipmpc.mpc.PlanarMPC`.
        horizon_s, dt_s, coarsen_after_s: Horizon and first interval (s), and the times when the intervals grow by
            ``dt_s`` (:func:`coarsening_intervals`), unless ``intervals_s`` gives the intervals one by one (s).
        weights: Cost weights (:data:`NONLINEAR_WEIGHTS` by default).
        friction_coefficient: The horizontal ground reaction stays within this times the vertical one at every point
            (``None``: no friction rows).
        least_vertical_share: The ground pushes with at least this share of the weight at every point.
        later_cop_margin_m, tightening_time_s: The CoP rows' margin grows from ``cop_margin_m`` now to this (m) over
            that time (s): a robust plan, redone at every call, that does not count on the whole foot later.
        iterations, max_iterations: SQP steps per solve: at least the first, and up to the second while the plan
            breaks its own rows on the exact pendulum and still moves (after a push is seen).
        slack_weight: Penalty per unit of slack (per metre of CoP).
        qp_rows, screen: How many rows the QP holds at most, and how near to binding a row must be to enter it (a
            change of the accelerations by ``screen``, rad/s² or m/s²; see :class:`_QP`).
        backend: ``"proxsuite"``: ProxQP's dense solver, the one this MPC uses (measured against its sparse one on the
            uncondensed multiple-shooting QP, which was ten times slower; see docs/nonlinear_mpc.md).
    """

    def __init__(
        self,
        params: PendulumParameters,
        limits: PlanarLimits,
        nominal_q,
        strategy: str = "full",
        horizon_s: float = 1.0,
        dt_s: float = 0.05,
        weights: MPCWeights | None = None,
        cop_margin_m: float = 0.003,
        reach_margin: float = 0.0,
        backend: str = "proxsuite",
        control_period_s: float = 0.01,
        push_duration_s: float | None = None,
        intervals_s=None,
        coarsen_after_s=(0.3, 0.7),
        friction_coefficient: float | None = None,
        least_vertical_share: float = 0.05,
        later_cop_margin_m: float | None = None,
        tightening_time_s: float = 0.3,
        iterations: int = 1,
        max_iterations: int = 8,
        slack_weight: float = 1e5,
        qp_rows: int = 80,
        screen: float = 50.0,
    ):
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
        if backend != "proxsuite":
            raise ValueError(f"the nonlinear MPC solves its QPs with ProxQP only: backend {backend!r} is not available")
        if intervals_s is None:
            intervals_s = coarsening_intervals(horizon_s, dt_s, coarsen_after_s)
        intervals_s = np.asarray(intervals_s, dtype=float)
        if intervals_s.ndim != 1 or intervals_s.size < 2 or not np.all(intervals_s > 0.0):
            raise ValueError(f"intervals_s must be at least two positive durations (s), got {intervals_s}")
        if push_duration_s is not None and not push_duration_s >= 0.0:
            raise ValueError(f"push_duration_s = {push_duration_s} must be >= 0 s, or None for pushes that stop now")
        if not 1 <= iterations <= max_iterations:
            raise ValueError(f"need 1 <= iterations <= max_iterations, got {iterations} and {max_iterations}")
        if friction_coefficient is not None and not friction_coefficient > 0.0:
            raise ValueError(f"friction_coefficient = {friction_coefficient} must be positive, or None for no friction")
        self.strategy = strategy
        self.pendulum = ReconfigurablePendulum(params)
        self.limits = limits
        self.nominal_q = np.array(nominal_q, dtype=float)
        self.weights = weights or NONLINEAR_WEIGHTS
        self.problem = build_nonlinear_problem(
            self.pendulum, limits, self.nominal_q, strategy, intervals_s, self.weights, cop_margin_m, reach_margin,
            friction_coefficient, least_vertical_share, later_cop_margin_m, tightening_time_s,
        )  # fmt: skip
        self.backend_name = backend
        self.observer = DisturbanceObserver(self.pendulum, control_period_s)
        self.replan_period_s = control_period_s
        self.push_duration_s = push_duration_s
        self.iterations, self.max_iterations = int(iterations), int(max_iterations)
        self.slack_weight = float(slack_weight)
        self.qp = _QP(self.problem, self.slack_weight, qp_rows, screen)
        # The rows at the current plan and at a trial step along it.
        self._evaluations = (_Evaluation(self.problem, params), _Evaluation(self.problem, params))
        self._previous: NonlinearPlan | None = None
        self._shift_maps: dict[float, np.ndarray] = {}

    # The robot loop's side of the MPC is the condensed one's: the observer, the frozen-coordinate servo, the inputs.
    frozen_gains = PlanarMPC.frozen_gains
    servo_acceleration = PlanarMPC.servo_acceleration
    control = PlanarMPC.control

    def warm_up(self, q, dq) -> None:
        """As :meth:`dipmpc.mpc.PlanarMPC.warm_up`: two solves at a standing state, of which only the QP workspace
        keeps a trace (the next solve starts its SQP from nothing, as a fresh MPC's would)."""
        for _ in range(2):
            self.solve(q, dq)
        self._previous = None

    def solve(self, q, dq, external_force_n: float = 0.0, servo_acceleration=None, push_ahead_s: float = 0.0,
              push_height_m: float | None = None) -> NonlinearPlan:
        """Plan from the current pendulum state ``(q, q̇)``; never raises on a bad numeric state (arguments as for
        :meth:`dipmpc.mpc.PlanarMPC.solve`: a push ``external_force_n`` at ``push_height_m`` above the pivot, the
        CoM's height when ``None``, held at that height over the horizon)."""
        start = time.perf_counter()
        problem = self.problem
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        if q.shape != (4,) or dq.shape != (4,):
            raise ValueError(f"q and dq must have shapes (4,), got {q.shape} and {dq.shape}")
        force = float(external_force_n) if math.isfinite(external_force_n) else 0.0
        if push_height_m is not None and not math.isfinite(push_height_m):
            force, push_height_m = 0.0, None
        servo = np.zeros(4)
        if servo_acceleration is not None:
            servo_acceleration = np.asarray(servo_acceleration, dtype=float)
            if np.isfinite(servo_acceleration).all():
                servo = servo_acceleration
        x0 = np.concatenate([problem.projection @ (q - self.nominal_q), problem.projection @ dq])
        previous = self._previous
        if not np.isfinite(x0).all():
            return self._fallback(np.zeros_like(x0), q, dq, servo, PlanStatus.INVALID_STATE, start, 0)
        height = 0.0
        if force:
            height = float(self.pendulum.com(q)[1]) if push_height_m is None else float(push_height_m)
        forces = self._point_forces(force, push_ahead_s if force else 0.0)
        # Should the push stop now, the same inputs accelerate the body by -M⁻¹ Q_push more.
        stop = np.zeros(4)
        if force:
            stop = -np.linalg.solve(self.pendulum.mass_matrix(q), self.pendulum.push_forces(q, force, height))
        accelerations = self._warm_start()
        arguments = (x0, q, dq, servo, height, forces, stop)
        here, there = self._evaluations
        n_free = problem.n_free
        here.rows(accelerations, *arguments, True)
        merit = here.merit(accelerations, self.slack_weight)
        gradient = problem.gradient_from_state @ x0
        iterations = steps = 0
        tolerance = SLACK_TOLERANCE
        while steps < self.max_iterations:
            solution, used = self.qp.solve(here, gradient, accelerations)
            iterations += used
            steps += 1
            if solution is None:
                break
            step = solution - accelerations
            # Line search on the exact penalty: the longest of 1, 1/2, ..., 1/32 that lowers it by a small share of
            # what the QP's model promised (Armijo). None does when the rows' linearisation fails this far from the
            # plan: the plan then stays.
            promised = max(merit - self.qp.model_value(solution, gradient), 0.0)
            length = 1.0
            while length >= 1.0 / 32.0:
                trial = accelerations + length * step
                there.rows(trial, *arguments, False)
                trial_merit = there.merit(trial, self.slack_weight)
                if trial_merit <= merit - 1e-4 * length * promised:
                    break
                length *= 0.5
            else:
                length, trial, trial_merit = 0.0, accelerations.copy(), merit
                there.values[:] = here.values
            if length < 1.0 and -there.values[problem.always_rows].min() > tolerance:
                # What is applied now must not stay outside its rows: those of the first interval's start are linear in
                # its accelerations, so the QP's answer for them meets them.
                trial[:n_free] = solution[:n_free]
                there.rows(trial, *arguments, False)
                trial_merit = there.merit(trial, self.slack_weight)
            accelerations, merit = trial, trial_merit
            here, there = there, here
            # More steps only while the plan breaks its own rows and still moves (a push just seen).
            if length == 0.0 or steps >= self.iterations and (
                here.largest_violation() <= tolerance or length * np.abs(step).max() < 1e-2
            ):
                break
            if steps < self.max_iterations:
                here.rows(accelerations, *arguments, True)
        if not np.isfinite(accelerations).all():
            return self._fallback(x0, q, dq, servo, PlanStatus.FAILED, start, iterations)
        if steps == 0 or solution is None:
            here.rows(accelerations, *arguments, False)
        slack = here.violations()
        status = PlanStatus.SLACK if max(slack.values()) > tolerance else PlanStatus.OPTIMAL
        plan = NonlinearPlan(
            self.strategy, status, slack, time.perf_counter() - start, iterations, problem, self.pendulum, x0,
            accelerations.reshape(problem.steps, problem.n_free), (q, dq, servo), (height, forces),
        )  # fmt: skip
        self._previous = plan
        return plan

    def _point_forces(self, force_n: float, push_ahead_s: float) -> np.ndarray:
        """The push (N) expected at each interval's start and end (2 N,): the one observed now, and the same force
        at the points within ``push_ahead_s`` (s) of now (a point as the push ends, to rounding, is not pushed)."""
        times = self.problem.times_s
        forces = np.zeros(2 * self.problem.steps)
        if force_n:
            forces[0::2] = np.where(times[:-1] < push_ahead_s - 1e-9, force_n, 0.0)
            forces[1::2] = np.where(times[1:] < push_ahead_s - 1e-9, force_n, 0.0)
            forces[0] = force_n
        return forces

    def _warm_start(self) -> np.ndarray:
        """The previous plan's accelerations moved on by the replanning period (zeros before the first plan)."""
        problem = self.problem
        if self._previous is None:
            return np.zeros(problem.n_accelerations)
        shift = self._shift_maps.get(self.replan_period_s)
        if shift is None:
            shift = self._shift_maps[self.replan_period_s] = _shift_map(problem.times_s, self.replan_period_s)
        return (shift @ self._previous._accelerations).ravel()

    def _fallback(self, x0, q, dq, servo, status, start, iterations) -> NonlinearPlan:
        """When no plan can be computed: keep the previous plan's accelerations (none before the first plan)."""
        problem = self.problem
        accelerations = (self._previous._accelerations if self._previous is not None
                         else np.zeros((problem.steps, problem.n_free)))  # fmt: skip
        q = np.where(np.isfinite(q), q, self.nominal_q)
        dq = np.where(np.isfinite(dq), dq, 0.0)
        return NonlinearPlan(
            self.strategy, status, {name: 0.0 for name in SLACKS}, time.perf_counter() - start, iterations, problem,
            self.pendulum, x0, accelerations, (q, dq, servo), (0.0, np.zeros(2 * problem.steps)),
        )  # fmt: skip


def coarsening_intervals(horizon_s: float, dt_s: float, coarsen_after_s=(0.3, 0.7)) -> np.ndarray:
    """The horizon's intervals (s): ``dt_s`` at first, one ``dt_s`` longer after each time in ``coarsen_after_s``
    (s from now), the last one ending at ``horizon_s``. A push is decided in the first few tenths of a second, where
    the plan needs its resolution; later intervals only have to keep the plan recoverable."""
    if not (dt_s > 0.0 and horizon_s >= 2 * dt_s):
        raise ValueError(f"horizon_s = {horizon_s} must hold at least two intervals of dt_s = {dt_s}")
    intervals, now = [], 0.0
    while now < horizon_s - 1e-9:
        length = dt_s * (1 + sum(now >= after - 1e-9 for after in coarsen_after_s))
        length = min(length, horizon_s - now)
        if length < 0.5 * dt_s and intervals:
            intervals[-1] += length  # no sliver of an interval at the end
        else:
            intervals.append(length)
        now += length
    return np.array(intervals)


def _shift_map(times_s: np.ndarray, elapsed_s: float) -> np.ndarray:
    """(N x N): each interval's acceleration as the average of a plan's over the same interval ``elapsed_s`` later
    (zero past the plan's end)."""
    starts, ends = times_s[:-1] + elapsed_s, times_s[1:] + elapsed_s
    overlap = np.clip(np.minimum(ends[:, None], times_s[None, 1:]) - np.maximum(starts[:, None], times_s[None, :-1]),
                      0.0, None)  # fmt: skip
    return overlap / (ends - starts)[:, None]


class _Evaluation:
    """The rows of one plan, evaluated by :func:`~dipmpc.mpc.nonlinear_kernels.horizon_rows`."""

    def __init__(self, problem: NonlinearProblem, params: PendulumParameters):
        self.problem = problem
        self.params = params
        self.values = np.empty(problem.n_rows)
        self.slopes = np.empty((problem.n_rows, 3 * problem.n_free))
        self._families = np.zeros(len(SLACKS))
        self._x0 = None

    def rows(self, accelerations, x0, q, dq, servo, height, forces, stop, with_slopes: bool) -> None:
        p, problem = self.params, self.problem
        self._x0 = x0
        nonlinear_kernels.horizon_rows(
            p.m1_kg, p.m2_kg, p.l1_m, p.gravity_m_s2, p.inertia1_kgm2, p.inertia2_kgm2, problem.times_s,
            problem.selection, problem.nominal_q, x0, accelerations, q, dq, servo, height, forces,
            problem.point_tightening_m, problem.row_matrix, problem.row_constant, problem.reach_matrix,
            problem.reach_constant, problem.reach_brake, problem.capture_low_m, problem.capture_high_m, stop,
            problem.stop_matrix, problem.stop_constant, with_slopes, self.values, self.slopes,
        )  # fmt: skip

    def merit(self, accelerations, slack_weight: float) -> float:
        """The exact penalty function: the cost plus each slack's penalty at the rows' violations."""
        problem = self.problem
        cost = 0.5 * accelerations @ problem.hessian @ accelerations + (problem.gradient_from_state @ self._x0) @ accelerations
        return float(cost + nonlinear_kernels.penalty(self.values, problem.slack_of_row, problem.slack_priority,
                                                      slack_weight, _SLACK_QUADRATIC))  # fmt: skip

    def largest_violation(self) -> float:
        nonlinear_kernels.family_violations(self.values, self.problem.family_of_row, self._families)
        return float((self._families * self.problem.family_scale).max())

    def violations(self) -> dict[str, float]:
        nonlinear_kernels.family_violations(self.values, self.problem.family_of_row, self._families)
        return dict(zip(SLACKS, (float(v) for v in self._families * self.problem.family_scale)))


_SLACK_QUADRATIC = 1e3


class _QP:
    """The SQP step's QP in ``[a; s]``: the cost, the rows linearised at the plan (``value + J (a - ā) + s >= 0``),
    the slacks ``s >= 0``; one ProxQP dense workspace, warm-started from the previous solution.

    Only rows that may bind enter it, at most ``slots`` of them: those of what is applied now (the first interval's
    start) always, those that held the previous solution, then those
    that a change of the accelerations by less than ``screen`` (rad/s², m/s²) could take to their bound, nearest
    first (:func:`~dipmpc.mpc.nonlinear_kernels.choose_rows`). A row keeps its slot while it stays in, so that its
    multiplier warm-starts the next solve.
    """

    def __init__(self, problem: NonlinearProblem, slack_weight: float, slots: int, screen: float):
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.problem = problem
        n_a, n_s = problem.n_accelerations, problem.n_slacks
        self.n_variables = n_a + n_s
        self.slots = int(min(slots, problem.n_rows))
        self.screen = float(screen)
        self.hessian = scipy.linalg.block_diag(problem.hessian, _SLACK_QUADRATIC * np.diag(problem.slack_priority))
        self.slack_gradient = slack_weight * problem.slack_priority
        self.constraints = np.zeros((self.slots, self.n_variables))
        self.lower = np.full(self.slots, -_INFINITY)
        self.upper = np.full(self.slots, _INFINITY)
        self.chosen = np.full(self.slots, -1, dtype=np.int64)
        self._wanted = np.zeros(problem.n_rows, dtype=np.bool_)
        self._distance = np.empty(problem.n_rows)
        self.variable_lower = np.full(self.n_variables, -_INFINITY)
        self.variable_upper = np.full(self.n_variables, _INFINITY)
        self.variable_lower[n_a:] = 0.0
        self.qp = proxsuite.proxqp.dense.QP(self.n_variables, 0, self.slots, True,
                                            dense_backend=proxsuite.proxqp.dense.DenseBackend.PrimalDualLDLT)  # fmt: skip
        settings = self.qp.settings
        settings.eps_abs = 1e-6
        settings.eps_rel = 0.0
        settings.max_iter = 1000
        settings.max_iter_in = 100
        settings.eps_primal_inf = 1e-12
        settings.eps_dual_inf = 1e-12
        settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False

    def model_value(self, accelerations, gradient) -> float:
        """The QP's objective at its solution, written as the merit function is: the cost at ``accelerations`` plus
        the slacks' penalties (``gradient`` the cost's in the accelerations, from the state)."""
        problem = self.problem
        slacks = self.qp.results.x[problem.n_accelerations :]
        cost = 0.5 * accelerations @ problem.hessian @ accelerations + gradient @ accelerations
        return float(cost + problem.slack_priority @ (self.slack_gradient / problem.slack_priority * slacks
                                                      + 0.5 * _SLACK_QUADRATIC * slacks**2))  # fmt: skip

    def solve(self, evaluation: _Evaluation, cost_gradient, accelerations):
        """The QP's accelerations (N n,) about the plan ``accelerations`` (whose rows ``evaluation`` holds, with their
        slopes; ``cost_gradient`` the cost's gradient from the state), and its iterations; ``None`` for accelerations
        when ProxQP did not converge."""
        problem = self.problem
        n_a = problem.n_accelerations
        # ProxQP keeps its results between solves: its multipliers of the slots are what warm-starts the next.
        multipliers = self.qp.results.z if self._initialised else np.zeros(self.slots + self.n_variables)
        nonlinear_kernels.choose_rows(problem.times_s, problem.n_free, problem.row_node, problem.row_interval,
                                      evaluation.values, evaluation.slopes, self.screen, problem.always_rows,
                                      self.chosen,
                                      multipliers[: self.slots], self._wanted, self._distance)  # fmt: skip
        nonlinear_kernels.assemble_rows(
            problem.times_s, problem.n_free, problem.row_node, problem.row_interval, evaluation.slopes, self.chosen,
            accelerations, evaluation.values, problem.slack_of_row, self.constraints, self.lower,
        )  # fmt: skip
        gradient = np.concatenate([cost_gradient, self.slack_gradient])
        if not self._initialised:
            self.qp.init(self.hessian, gradient, None, None, self.constraints, self.lower, self.upper,
                         self.variable_lower, self.variable_upper)  # fmt: skip
            self._initialised = True
        else:
            self.qp.update(g=gradient, C=self.constraints, l=self.lower)
        self.qp.solve()
        info = self.qp.results.info
        iterations = int(info.iter)
        if info.status != self._proxqp.QPSolverOutput.PROXQP_SOLVED:
            settings = self.qp.settings
            settings.initial_guess = self._proxqp.InitialGuess.NO_INITIAL_GUESS
            self.qp.init(self.hessian, gradient, None, None, self.constraints, self.lower, self.upper,
                         self.variable_lower, self.variable_upper)  # fmt: skip
            self.qp.solve()
            settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            info = self.qp.results.info
            iterations += int(info.iter)
            if info.status != self._proxqp.QPSolverOutput.PROXQP_SOLVED:
                return None, iterations
        return self.qp.results.x[:n_a].copy(), iterations
