r"""The condensed balance QP of one plane: built once, only its vectors change from tick to tick.

Decision variables are the generalised accelerations of the free coordinates, piecewise constant over the
horizon's intervals, and a few slack variables. With accelerations as inputs the prediction model is an exact
double integrator; the physics (gravity, the centre of pressure, torques) enters through the constraints, which
are affine in the state and the accelerations once the inverse dynamics are linearised about the standing
posture at rest. Everything that depends only on the model is computed here, once:

.. math::

    X = \Phi x_0 + \Psi a, \qquad
    \min_{a, s} \tfrac12 [a; s]^T H [a; s] + (G x_0 + g_s)^T [a; s]
    \quad \text{s.t.} \quad l_0 - L x_0 \le C [a; s] \le u_0 - L x_0, \; s \ge 0.

Strategies freeze coordinates: ``q = q* + E z`` with ``E`` selecting the free directions (``ankle``: the two
rods turn together and the masses stay; ``hip``: both leans free; ``full``: all four).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..limits import PlanarLimits
from ..pendulum import (
    ACTUATION,
    ACTUATION_INVERSE,
    ReconfigurablePendulum,
    forces_and_reaction,
)
from . import kernels

STRATEGIES = ("ankle", "hip", "full")

_SELECTIONS = {
    "ankle": np.array([[1.0], [1.0], [0.0], [0.0]]),
    "hip": np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]),
    "full": np.eye(4),
}

# Slack families: how much each group of soft constraints had to give, in the unit given. ``cop_now_m`` is the
# CoP of the interval that starts now (beyond it the foot tips at once), ``cop_m`` that of later intervals;
# ``friction`` the horizontal ground reaction beyond the friction's share of the vertical one, per unit of weight.
SLACKS = ("cop_now_m", "cop_m", "capture_m", "reach", "friction")
# Large so that slack is used only when nothing else works; the CoP now gives last. One slack covers a family's
# rows over the whole horizon, so the penalty is exact only above the sum of their multipliers, measured up to 9e5
# after large pushes: there a plan may take a few mm of CoP slack it could avoid (tests/test_mpc.py).
_SLACK_LINEAR_WEIGHT = 1e5
_SLACK_QUADRATIC_WEIGHT = 1e3
_SLACK_PRIORITY = {"cop_now_m": 100.0}
_INFINITY = 1e20
# How much of the CoP margin the first interval may spend should a push stop before the next plan (see
# CondensedProblem._push_may_stop). Measured on g1 pushed backward under `full`: all of it tips the foot by 0.1 mm
# at the push's end; half of it costs the ankle and hip strategies one bisection step (0.25 N s).
_PUSH_STOP_MARGIN_SHARE = 0.8


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights (dimensionless per unit of the quantity named).

    Stage cost per interval: ``w_lean θ1² + w_hip (θ2 - θ1)² + w_k (k1² + k2²)`` on deviations from the
    standing posture, ``w_rate`` times the squared rates (rad/s, and k per s), and ``w_acceleration`` times
    the squared accelerations. The hip and mass-shift deviations cost more than the lean so that small pushes
    are taken by the ankles and the rest is recruited only when the centre of pressure runs out.
    """

    lean: float = 10.0
    hip: float = 200.0
    k: float = 2000.0
    rate: float = 1.0
    acceleration: float = 1e-2


@dataclass
class CondensedProblem:
    """The cached matrices of one plane's QP (see the module docstring)."""

    n_free: int
    steps: int
    dt_s: float
    selection: np.ndarray  # E (4 x n_free)
    projection: np.ndarray  # (n_free x 4): z = projection @ (q - q*), mass-weighted
    phi: np.ndarray  # stacked predicted states x_1..x_N from x_0
    psi: np.ndarray  # ... from the accelerations
    hessian: np.ndarray
    gradient_from_state: np.ndarray  # G
    gradient_constant: np.ndarray  # g_s (slack penalties)
    constraints: np.ndarray  # C
    lower_constant: np.ndarray
    upper_constant: np.ndarray
    bounds_from_state: np.ndarray  # L
    variable_lower: np.ndarray
    variable_upper: np.ndarray
    slack_columns: dict[str, int]
    input_constant: np.ndarray  # u* (inverse dynamics at standing)
    input_from_state: np.ndarray  # U_z
    input_from_acceleration: np.ndarray  # U_a
    nominal_q: np.ndarray  # the standing pendulum q* the rows are linearised about
    cop_from_state: np.ndarray  # linearised CoP: p = cop_constant + ...
    cop_from_acceleration: np.ndarray
    cop_constant: float
    reaction_from_acceleration: np.ndarray = None  # (2 x n_free): ground reaction per acceleration at standing
    # Per node k of the horizon, its rows of the kinds that depend on the dynamics: (row, "cop", support bound)
    # or (row, "input", input index).
    node_rows: list[list[tuple[int, str, float]]] = field(default_factory=list)
    # The same rows as arrays, for the per-tick corrections. Every node has the same kinds of rows in the same
    # order, each a linear function of the node's "dynamics": the generalised forces M q̈ + b and the reaction's
    # m1 p̈1 + m2 p̈2 (6, see pendulum.forces_and_reaction), whose linear model about standing at rest is
    # dynamics_constant + dynamics_from_state δz + dynamics_from_acceleration a.
    node_row_indices: np.ndarray = None  # (N x r) row of C of each node's r dynamics rows
    row_from_dynamics: np.ndarray = None  # (r x 6)
    dynamics_constant: np.ndarray = None  # (6,)
    dynamics_from_state: np.ndarray = None  # (6 x n_free)
    dynamics_from_acceleration: np.ndarray = None  # (6 x n_free)
    # Per dynamics row (r,): +1 for a CoP row bounded above (the front edge), -1 below (the back edge), 0 otherwise.
    cop_row_sides: np.ndarray = None
    # Bounds (r,) of each dynamics row on the exact dynamics d, row_lower <= row_from_dynamics @ d <= row_upper
    # (the CoP inside the margin-reduced support, the inputs within their limits), for relinearised_rows.
    dynamics_row_lower: np.ndarray = None
    dynamics_row_upper: np.ndarray = None
    # The states x_0..x_{N-1} at the intervals' starts, from x_0 and from the accelerations (2 n N x 2 n, x N n).
    start_from_state: np.ndarray = None
    start_from_acceleration: np.ndarray = None
    cop_margin_m: float = 0.0  # distance (m) the CoP rows keep from the support's edges
    # Maps from a plan's [x_0; a] to its states moved on by a given time (s), by time (see shifted_node_map).
    _shifted_node_maps: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    # (4,) zeros: the generalised forces of no push, and the accelerations of no servo.
    _zeros: np.ndarray = field(default_factory=lambda: np.zeros(4), init=False, repr=False, compare=False)
    _no_stop: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False, compare=False)
    _no_plan: np.ndarray = field(default_factory=lambda: np.zeros(0), init=False, repr=False, compare=False)
    _no_map: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), init=False, repr=False, compare=False)

    def qp_terms(
        self, pendulum: ReconfigurablePendulum, q, dq, servo_acceleration, previous_plan, elapsed_s: float,
        constraints: np.ndarray, external_force_n: float = 0.0, expected_acceleration=None, push_ahead_s: float = 0.0,
        push_height_m: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The QP's free initial state, gradient and bounds at ``(q, q̇)`` (4,), with the dynamics rows made exact,
        and the first interval's bound shifts for a push that may stop (zeros without a push); ``None`` when the
        state is not finite.

        The rows are linearised about standing at rest, and are wrong far from it (the trunk bent by 0.3 rad changes
        the inertia and the gravity torques by tens of percent). At each node the exact inverse dynamics and ground
        reaction are evaluated and the bounds moved by their difference to the linear model:

        - node 0 is now, at the actual state: its rows' coefficients on the planned accelerations are evaluated
          there too (rewritten in ``constraints``, the QP's matrix), so its shifts are the parts that do not depend
          on the plan (gravity at the actual lean, Coriolis and centrifugal terms, a horizontal force
          ``external_force_n`` (N) known to act now at ``push_height_m`` above the pivot (the CoM's height when
          ``None``), and ``servo_acceleration`` (4,), what a
          servo holding the frozen coordinates adds to the plan's); with a force, its CoP rows also hold should the
          force stop now (:meth:`_push_may_stop`; ``expected_acceleration`` (4,), what the plan is likely to add to
          the servo's, e.g. the previous plan's first accelerations, gives the vertical reaction there);
        - nodes 1..N-1 follow a trajectory the next plan will stay close to: ``previous_plan``, the previous plan's
          ``[x_0; a]`` (``None`` for none), moved on by ``elapsed_s``. The constraints become exact on that
          trajectory, a real-time iteration on their values. The nodes that start within ``push_ahead_s`` (s) of
          now are expected to be pushed too, by the same force (see :class:`~dipmpc.mpc.PlanarMPC`'s
          ``push_duration_s``).

        One compiled call (:func:`dipmpc.mpc.kernels.mpc_qp_terms`) but for the push's stop.
        """
        params = pendulum.params
        push, height = self._push_now(pendulum, q, external_force_n, push_height_m)
        servo = self._zeros if servo_acceleration is None else servo_acceleration
        if previous_plan is None:
            previous_plan, shifted_map = self._no_plan, self._no_map
        else:
            shifted_map = self.shifted_node_map(elapsed_s)
        finite, x0, gradient, lower, upper, coefficients = kernels.mpc_qp_terms(
            params.m1_kg, params.m2_kg, params.l1_m, params.gravity_m_s2, params.inertia1_kgm2, params.inertia2_kgm2,
            q, dq, servo, previous_plan, shifted_map, self.nominal_q, self.projection, self.selection,
            self.gradient_from_state, self.gradient_constant, self.bounds_from_state, self.lower_constant,
            self.upper_constant, push, float(external_force_n), self.push_nodes_ahead(push_ahead_s), height,
            self.dynamics_constant, self.dynamics_from_state, self.dynamics_from_acceleration, self.row_from_dynamics,
            self.node_row_indices, constraints,
        )  # fmt: skip
        if not finite:
            return None
        stop = self._no_stop
        if external_force_n:
            # The vertical reaction now, were the previous plan's accelerations applied (this plan's are unknown).
            vertical = params.total_mass_kg * params.gravity_m_s2 + forces_and_reaction(params, q, dq, servo)[5]
            if expected_acceleration is not None:
                vertical += coefficients[5] @ expected_acceleration
            stop = self._push_may_stop(coefficients, push, external_force_n, vertical)
            self._tighten_first_interval(lower, upper, stop)
        return x0, gradient, lower, upper, stop

    def _push_now(
        self, pendulum: ReconfigurablePendulum, q, force_n: float, height_m: float | None = None
    ) -> tuple[np.ndarray, float]:
        """The generalised forces (4,) of a push ``force_n`` (N) at ``height_m`` above the pivot now (the CoM's height
        when ``None``), and that height (m)."""
        if not force_n:
            return self._zeros, 0.0
        height = pendulum.com(q)[1] if height_m is None else float(height_m)
        return pendulum.push_forces(q, force_n, height), height

    def _tighten_first_interval(self, lower: np.ndarray, upper: np.ndarray, stop: np.ndarray) -> None:
        """Move the first interval's row bounds by the push-may-stop shifts ``stop`` (none when empty)."""
        if stop.size:
            first_rows = self.node_row_indices[0]
            lower[first_rows] -= stop
            upper[first_rows] -= stop

    def push_nodes_ahead(self, push_ahead_s: float) -> int:
        """How many nodes after node 0 start within ``push_ahead_s`` (s) of now."""
        if not push_ahead_s > 0.0:
            return 0
        if push_ahead_s >= self.steps * self.dt_s:
            return self.steps - 1
        # A node starting as the push ends (to rounding) is not pushed.
        return max(0, math.ceil(push_ahead_s / self.dt_s - 1e-9) - 1)

    def relinearised_rows(
        self, pendulum: ReconfigurablePendulum, x0, accelerations, q, servo_acceleration, constraints, lower, upper,
        stop, external_force_n: float = 0.0, push_ahead_s: float = 0.0, push_height_m: float | None = None,
    ) -> None:
        """Rewrite the dynamics rows of ``constraints`` and their bounds ``lower``, ``upper`` linearised about the plan
        ``accelerations`` (N n,) from the free state ``x0``: values and slopes exact on it (a step of sequential
        quadratic programming), where :meth:`qp_terms` keeps the slopes at standing.

        Far from standing the slopes matter too: the centrifugal and Coriolis terms have none at rest, the gravity
        terms' go with the leans' cosines. ``q`` (4,) is the state (for the push's height), ``stop`` the first
        interval's shifts from :meth:`qp_terms`; the other arguments are as there. The slopes in the state are
        central differences of the compiled dynamics (:func:`dipmpc.mpc.kernels.mpc_relinearised_rows`), those in the
        accelerations exact.
        """
        params = pendulum.params
        servo = self._zeros if servo_acceleration is None else servo_acceleration
        push, height = self._push_now(pendulum, q, external_force_n, push_height_m)
        kernels.mpc_relinearised_rows(
            params.m1_kg, params.m2_kg, params.l1_m, params.gravity_m_s2, params.inertia1_kgm2, params.inertia2_kgm2,
            x0, accelerations, self.start_from_state, self.start_from_acceleration, self.selection, self.nominal_q,
            servo, push, float(external_force_n), self.push_nodes_ahead(push_ahead_s), height, self.row_from_dynamics,
            self.dynamics_row_lower, self.dynamics_row_upper, self.node_row_indices, constraints, lower, upper,
        )  # fmt: skip
        self._tighten_first_interval(lower, upper, stop)

    def _push_may_stop(self, coefficients: np.ndarray, push: np.ndarray, force_n: float,
                       vertical_reaction_n: float) -> np.ndarray:
        """Bound shifts (r,) of node 0's rows that keep its CoP inside the support should the push stop now.

        The inputs planned now hold until the next plan, but the push they are planned with (``force_n`` (N),
        the observer's estimate over the last period; ``push`` its generalised forces) may end before that. The
        same inputs then accelerate the body by ``Δq̈ = -M⁻¹ f_push`` more, which changes the ground reaction by
        ``ΔR = (m1 J1 + m2 J2) Δq̈ + (F, 0)`` (the push no longer takes its part of the horizontal reaction): a
        CoP row's value, ``R_z (p_CoP - p)``, moves by a constant given the state. Each CoP row is tightened by
        what of it the margin cannot take: for the one period such a stop lasts, the CoP may use the margin
        (kept for the model's errors along the plan) up to the support's edge. The margin's share of a row is
        ``margin R_z``, taken at ``vertical_reaction_n`` (N), an estimate of R_z now, as the plan's own R_z is not
        known before it is solved; only :data:`_PUSH_STOP_MARGIN_SHARE` of it, for that estimate's error and the
        CoP's drift over the period. ``coefficients`` are :meth:`ReconfigurablePendulum.acceleration_coefficients`
        at the current state. Input rows do not move: the inputs are the same.
        """
        reaction_change = coefficients[4:] @ -np.linalg.solve(coefficients[:4], push)
        reaction_change[0] += force_n
        change = self.row_from_dynamics[:, 4:] @ reaction_change  # (r,)
        allowance = _PUSH_STOP_MARGIN_SHARE * self.cop_margin_m * max(vertical_reaction_n + reaction_change[1], 0.0)
        sides = self.cop_row_sides
        return np.where(sides > 0, np.maximum(change - allowance, 0.0),
                        np.where(sides < 0, np.minimum(change + allowance, 0.0), 0.0))  # fmt: skip

    def shifted_node_map(self, elapsed_s: float) -> np.ndarray:
        """The linear map (3 * 4 * (N-1) x (2 n_free + N n_free)) from a plan's ``[x_0; a]`` to its
        ``(q - q*, q̇, q̈)`` at nodes ``1..N-1`` of a horizon starting ``elapsed_s`` (s) later, as (3, 4, N-1).

        It depends only on the horizon and ``elapsed_s`` (the replanning period), so it is built once per
        ``elapsed_s``: the plan moved on is then one matrix-vector product per tick.
        """
        key = float(elapsed_s)
        found = self._shifted_node_maps.get(key)
        if found is not None:
            return found
        steps, n, dt = self.steps, self.n_free, self.dt_s
        n_inputs = steps * n
        times = elapsed_s + dt * np.arange(1, steps)
        interval = np.minimum((times // dt).astype(int), steps - 1)
        into = (times - interval * dt)[:, None, None]
        # [x_0; x_1; ...; x_N] and a_0..a_{N-1} as maps of [x_0; a].
        states = np.vstack([np.eye(2 * n, 2 * n + n_inputs), np.hstack([self.phi, self.psi])]).reshape(
            steps + 1, 2 * n, 2 * n + n_inputs)  # fmt: skip
        inputs = np.hstack([np.zeros((n_inputs, 2 * n)), np.eye(n_inputs)]).reshape(steps, n, 2 * n + n_inputs)
        z, rate, acceleration = states[interval, :n], states[interval, n:], inputs[interval]  # (N-1, n, columns)
        free = np.stack([z + rate * into + 0.5 * acceleration * into**2, rate + acceleration * into, acceleration])
        # Free coordinates to the four: (3, N-1, 4, columns), then coordinate-major.
        full = np.einsum("ij,skjc->sikc", self.selection, free)
        found = np.ascontiguousarray(full).reshape(3 * 4 * (steps - 1), -1)
        self._shifted_node_maps[key] = found
        return found

    @property
    def n_variables(self) -> int:
        return self.hessian.shape[0]


def build_problem(
    pendulum: ReconfigurablePendulum,
    limits: PlanarLimits,
    nominal_q: np.ndarray,
    strategy: str,
    horizon_s: float,
    dt_s: float,
    weights: MPCWeights,
    cop_margin_m: float,
    reach_margin: float = 0.0,
    hold_force_rows: bool = False,
    friction_coefficient: float | None = None,
) -> CondensedProblem:
    """Condense the QP of ``strategy`` about the standing pendulum ``nominal_q`` (at rest).

    The CoP rows keep ``cop_margin_m`` (m) from the support's edges, the reach rows ``reach_margin`` from the reach
    ranges' ends (rad for the lean and the hip angle, k for the mass positions), or less where the standing posture is
    nearer than that to an end. The mass-shift forces' rows are in ``full``'s QP, and in the others' too with
    ``hold_force_rows`` (there they hold the masses: see :class:`~dipmpc.mpc.PlanarMPC`'s ``relinearise``). With a
    ``friction_coefficient`` μ, every interval's horizontal ground reaction stays within μ times the vertical one,
    ``|R_h| <= μ R_z``, so that a plan never asks the feet for more than they can pass by friction."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
    if not reach_margin >= 0.0:
        raise ValueError(f"reach_margin = {reach_margin} must be >= 0 (rad for the angles, k for the mass positions)")
    steps = int(round(horizon_s / dt_s))
    if steps < 2 or abs(steps * dt_s - horizon_s) > 1e-9:
        raise ValueError(f"horizon_s = {horizon_s} must be a multiple (>= 2) of dt_s = {dt_s}")
    params = pendulum.params
    selection = _SELECTIONS[strategy]
    n = selection.shape[1]
    q_star = np.asarray(nominal_q, dtype=float)
    zero = np.zeros(4)
    mass = pendulum.mass_matrix(q_star)
    projection = np.linalg.solve(selection.T @ mass @ selection, selection.T @ mass)

    # Double integrator, exact over one interval.
    a_step = np.block([[np.eye(n), dt_s * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    b_step = np.vstack([0.5 * dt_s**2 * np.eye(n), dt_s * np.eye(n)])
    phi, psi = _condense(a_step, b_step, steps)
    # States x_0..x_{N-1}, for the constraints at the start of each interval.
    phi0 = np.vstack([np.eye(2 * n), phi[: -2 * n]])
    psi0 = np.vstack([np.zeros((2 * n, steps * n)), psi[: -2 * n]])

    # Linearised inverse dynamics at standing: u = u* + U_z δz + U_a a.
    db_dq, _ = pendulum.bias_derivatives(q_star, zero)
    input_constant = ACTUATION_INVERSE @ pendulum.bias(q_star, zero)
    input_from_state = ACTUATION_INVERSE @ db_dq @ selection
    input_from_acceleration = ACTUATION_INVERSE @ mass @ selection
    j1, j2 = pendulum.jacobians(q_star)
    reaction_from_acceleration = (params.m1_kg * j1 + params.m2_kg * j2) @ selection  # (2 x n)
    weight_n = params.total_mass_kg * params.gravity_m_s2
    # Linearised CoP p = -(τ1 + h R_h) / R_z, about R_z = m g.
    moment_from_acceleration = -input_from_acceleration[0] - params.ankle_height_m * reaction_from_acceleration[0]
    cop_constant = -input_constant[0] / weight_n
    cop_from_state = -input_from_state[0] / weight_n
    cop_from_acceleration = (moment_from_acceleration + input_constant[0] / weight_n * reaction_from_acceleration[1]) / weight_n

    rows: list[tuple[np.ndarray, np.ndarray, float, float, str | None, float]] = []
    # For each row: ("cop", support bound) or ("input", input index), to evaluate it at the actual state.
    row_kinds: list[tuple[str, float]] = []
    node_rows: list[list[tuple[int, str, float]]] = []
    # Each row: (coefficients on x_k (2n), on a_k (n), lower, upper, slack family, slack scale).
    cop_low, cop_high = limits.with_cop_margin(cop_margin_m).cop_range_m
    state_part = np.concatenate([-input_from_state[0], np.zeros(n)])
    for bound, sign in ((cop_high, 1.0), (cop_low, -1.0)):
        # -τ1 - h R_h - p R_z <= 0 (upper) and >= 0 (lower), R_z = m g + Rz_a a.
        coefficients_a = moment_from_acceleration - bound * reaction_from_acceleration[1]
        constant = input_constant[0] + bound * weight_n
        # The slack is in metres of CoP: one metre is a moment of m g.
        if sign > 0:
            rows.append((state_part, coefficients_a, -_INFINITY, constant, "cop_m", -weight_n))
        else:
            rows.append((state_part, coefficients_a, constant, _INFINITY, "cop_m", weight_n))
        row_kinds.append(("cop", bound))
    input_rows = [(0, limits.ankle_torque_max_nm)]
    if strategy != "ankle":
        input_rows.append((1, limits.hip_torque_max_nm))
    if strategy == "full" or hold_force_rows:
        input_rows += [(2, limits.force1_range_n), (3, limits.force2_range_n)]
    for index, bound in input_rows:
        low, high = (-bound, bound) if np.isscalar(bound) else bound
        if math.isinf(high):
            continue
        rows.append((
            np.concatenate([input_from_state[index], np.zeros(n)]), input_from_acceleration[index],
            low - input_constant[index], high - input_constant[index], None, 0.0,
        ))  # fmt: skip
        row_kinds.append(("input", index))
    if friction_coefficient is not None:
        if not (math.isfinite(friction_coefficient) and friction_coefficient > 0.0):
            raise ValueError(f"friction_coefficient must be a positive number, got {friction_coefficient!r}")
        # ±R_h - μ R_z <= 0 with R_z = m g + Rz_a a: the slack is in units of the weight.
        for sign in (1.0, -1.0):
            coefficients_a = sign * reaction_from_acceleration[0] - friction_coefficient * reaction_from_acceleration[1]
            rows.append((np.zeros(2 * n), coefficients_a, -_INFINITY, friction_coefficient * weight_n, "friction",
                         -weight_n))  # fmt: skip
            row_kinds.append(("friction", sign * friction_coefficient))

    # Reach ranges on the predicted states x_1..x_N: θ1, θ2 - θ1, k1, k2 (those the strategy can move).
    reach = limits.reach
    reach_rows = [
        (np.array([1.0, 0.0, 0.0, 0.0]), reach.theta1_rad, q_star[0]),
        (np.array([-1.0, 1.0, 0.0, 0.0]), reach.hip_angle_rad, q_star[1] - q_star[0]),
        (np.array([0.0, 0.0, 1.0 / params.l1_m, 0.0]), reach.k1, q_star[2] / params.l1_m),
        (np.array([0.0, 0.0, 0.0, 1.0 / params.l2_m]), reach.k2, q_star[3] / params.l2_m),
    ]
    state_rows = []
    for direction, (low, high), standing in reach_rows:
        coefficients = direction @ selection
        if np.abs(coefficients).max() < 1e-12:
            continue
        # Never past the standing posture, which some robots stand near a range's end with (g1's k1: 0.008 from it).
        low, high = min(low + reach_margin, standing), max(high - reach_margin, standing)
        state = np.concatenate([coefficients, np.zeros(n)])
        state_rows.append((state, low - standing, high - standing))

    # Terminal capture point (divergent component of motion) inside the support.
    com_height = pendulum.com(q_star)[1]
    omega = math.sqrt(params.gravity_m_s2 / com_height)
    com_jacobian = (params.m1_kg * j1[0] + params.m2_kg * j2[0]) @ selection / params.total_mass_kg
    capture = np.concatenate([com_jacobian, com_jacobian / omega])
    capture_standing = pendulum.com(q_star)[0]

    # Assemble C [a; s] with bounds affine in x_0.
    slack_columns = {name: steps * n + i for i, name in enumerate(SLACKS)}
    n_variables = steps * n + len(SLACKS)
    blocks, lowers, uppers, from_state = [], [], [], []

    def add(coefficients_on_a, coefficients_on_x0, low, high, slack=None, scale=0.0):
        row = np.zeros(n_variables)
        row[: steps * n] = coefficients_on_a
        if slack is not None:
            row[slack_columns[slack]] = scale
        blocks.append(row)
        lowers.append(low)
        uppers.append(high)
        from_state.append(coefficients_on_x0)

    for k in range(steps):
        select_a = np.zeros((n, steps * n))
        select_a[:, k * n : (k + 1) * n] = np.eye(n)
        x_from_a, x_from_x0 = psi0[2 * n * k : 2 * n * (k + 1)], phi0[2 * n * k : 2 * n * (k + 1)]
        node_rows.append([])
        for (on_x, on_a, low, high, slack, scale), kind in zip(rows, row_kinds):
            node_rows[k].append((len(blocks), *kind))
            if k == 0:
                # The interval that starts now is physical: beyond the support the foot tips now, so its CoP
                # gives only as a last resort (and it is evaluated at the actual state, see qp_terms).
                slack = "cop_now_m" if slack == "cop_m" else slack
            add(on_x @ x_from_a + on_a @ select_a, on_x @ x_from_x0, low, high, slack, scale)
    for k in range(steps):
        x_from_a, x_from_x0 = psi[2 * n * k : 2 * n * (k + 1)], phi[2 * n * k : 2 * n * (k + 1)]
        for on_x, low, high in state_rows:
            add(on_x @ x_from_a, on_x @ x_from_x0, -_INFINITY, high, "reach", -1.0)
            add(on_x @ x_from_a, on_x @ x_from_x0, low, _INFINITY, "reach", 1.0)
    x_from_a, x_from_x0 = psi[-2 * n :], phi[-2 * n :]
    add(capture @ x_from_a, capture @ x_from_x0, -_INFINITY, cop_high - capture_standing, "capture_m", -1.0)
    add(capture @ x_from_a, capture @ x_from_x0, cop_low - capture_standing, _INFINITY, "capture_m", 1.0)

    constraints = np.array(blocks)
    bounds_from_state = np.array(from_state)
    node_row_indices = np.array([[row for row, *_ in rows] for rows in node_rows], dtype=int)
    row_from_dynamics = _row_from_dynamics(row_kinds, params.ankle_height_m)
    # The rows' linear model in terms of the dynamics (generalised forces S u, and the reaction beyond m g).
    dynamics_constant = np.concatenate([ACTUATION @ input_constant, np.zeros(2)])
    dynamics_from_state = np.vstack([ACTUATION @ input_from_state, np.zeros((2, n))])
    dynamics_from_acceleration = np.vstack([ACTUATION @ input_from_acceleration, reaction_from_acceleration])

    # Cost: stage weights on q-deviations and rates, LQR value of the double integrator at the end.
    deviation = np.zeros((4, 4))
    for direction, weight in ((np.array([1.0, 0, 0, 0]), weights.lean), (np.array([-1.0, 1, 0, 0]), weights.hip),
                              (np.array([0, 0, 1 / params.l1_m, 0]), weights.k),
                              (np.array([0, 0, 0, 1 / params.l2_m]), weights.k)):  # fmt: skip
        deviation += weight * np.outer(direction, direction)
    rate = weights.rate * np.diag([1.0, 1.0, 1 / params.l1_m**2, 1 / params.l2_m**2]) + 0.1 * deviation
    stage = scipy.linalg.block_diag(selection.T @ deviation @ selection, selection.T @ rate @ selection)
    acceleration = weights.acceleration * selection.T @ np.diag([1.0, 1.0, 1 / params.l1_m**2, 1 / params.l2_m**2]) @ selection
    terminal = scipy.linalg.solve_discrete_are(a_step, b_step, stage, acceleration)
    state_weights = scipy.linalg.block_diag(*([stage] * (steps - 1) + [terminal]))
    hessian = np.zeros((n_variables, n_variables))
    hessian[: steps * n, : steps * n] = psi.T @ state_weights @ psi + np.kron(np.eye(steps), acceleration)
    priority = np.array([_SLACK_PRIORITY.get(name, 1.0) for name in SLACKS])
    hessian[steps * n :, steps * n :] = _SLACK_QUADRATIC_WEIGHT * np.diag(priority)
    gradient_from_state = np.zeros((n_variables, 2 * n))
    gradient_from_state[: steps * n] = psi.T @ state_weights @ phi
    gradient_constant = np.zeros(n_variables)
    gradient_constant[steps * n :] = _SLACK_LINEAR_WEIGHT * priority
    variable_lower = np.full(n_variables, -_INFINITY)
    variable_upper = np.full(n_variables, _INFINITY)
    variable_lower[steps * n :] = 0.0
    return CondensedProblem(
        n_free=n, steps=steps, dt_s=dt_s, selection=selection, projection=projection, phi=phi, psi=psi,
        nominal_q=q_star,
        hessian=0.5 * (hessian + hessian.T), gradient_from_state=gradient_from_state,
        gradient_constant=gradient_constant, constraints=constraints, lower_constant=np.array(lowers),
        upper_constant=np.array(uppers), bounds_from_state=bounds_from_state, variable_lower=variable_lower,
        variable_upper=variable_upper, slack_columns=slack_columns, input_constant=input_constant,
        input_from_state=input_from_state, input_from_acceleration=input_from_acceleration,
        cop_from_state=cop_from_state, cop_from_acceleration=cop_from_acceleration, cop_constant=cop_constant,
        reaction_from_acceleration=reaction_from_acceleration,
        node_rows=node_rows, node_row_indices=node_row_indices, row_from_dynamics=row_from_dynamics,
        dynamics_row_lower=_exact_bounds(np.array(lowers)[node_row_indices[0]], row_from_dynamics @ dynamics_constant),
        dynamics_row_upper=_exact_bounds(np.array(uppers)[node_row_indices[0]], row_from_dynamics @ dynamics_constant),
        start_from_state=phi0, start_from_acceleration=psi0,
        cop_row_sides=np.array([(1.0 if value == cop_high else -1.0) if kind == "cop" else 0.0
                                for kind, value in row_kinds]),
        cop_margin_m=cop_margin_m,
        dynamics_constant=dynamics_constant, dynamics_from_state=dynamics_from_state,
        dynamics_from_acceleration=dynamics_from_acceleration,
    )  # fmt: skip


def _exact_bounds(bounds: np.ndarray, linear_constant: np.ndarray) -> np.ndarray:
    """A dynamics row's bounds on the exact dynamics from its bounds in the QP about standing, which leave out the
    linear model's constant part: infinite bounds stay as they are."""
    return np.where(np.abs(bounds) < 0.5 * _INFINITY, bounds + linear_constant, bounds)


def _row_from_dynamics(row_kinds: list[tuple[str, float]], ankle_height_m: float) -> np.ndarray:
    """Each dynamics row's value as a linear function (r x 6) of a node's dynamics (generalised forces S u, and
    the reaction beyond m g; see CondensedProblem).

    An ``("input", i)`` row bounds input ``i`` (``u = S⁻¹ (S u)``); a ``("cop", p)`` row bounds
    ``-τ1 - h R_h - p R_z``, the ankle's moment balance with the CoP at ``p``, h the ankle's height (m); a
    ``("friction", ±μ)`` row bounds ``±R_h - μ R_z`` (its bound holds the ``μ m g`` of the weight).
    """
    rows = np.zeros((len(row_kinds), 6))
    for i, (kind, value) in enumerate(row_kinds):
        if kind == "cop":
            rows[i, :4] = -ACTUATION_INVERSE[0]
            rows[i, 4:] = (-ankle_height_m, -value)
        elif kind == "friction":
            rows[i, 4:] = (math.copysign(1.0, value), -abs(value))
        else:
            rows[i, :4] = ACTUATION_INVERSE[int(value)]
    return rows


def _condense(a_step: np.ndarray, b_step: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Φ, Ψ with [x_1; ...; x_N] = Φ x_0 + Ψ [a_0; ...; a_{N-1}]."""
    nx, nu = b_step.shape
    phi = np.zeros((steps * nx, nx))
    psi = np.zeros((steps * nx, steps * nu))
    power = np.eye(nx)
    powers = []
    for _ in range(steps):
        powers.append(power)
        power = a_step @ power
    for k in range(steps):
        phi[k * nx : (k + 1) * nx] = powers[k + 1] if k + 1 < steps else a_step @ powers[k]
        for j in range(k + 1):
            psi[k * nx : (k + 1) * nx, j * nu : (j + 1) * nu] = powers[k - j] @ b_step
    return phi, psi
