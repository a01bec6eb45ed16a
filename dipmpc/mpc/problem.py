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
from ..pendulum import ACTUATION_INVERSE, ReconfigurablePendulum, bias_terms, mass_accelerations, mass_matrix_rows

STRATEGIES = ("ankle", "hip", "full")

_SELECTIONS = {
    "ankle": np.array([[1.0], [1.0], [0.0], [0.0]]),
    "hip": np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]),
    "full": np.eye(4),
}

# Slack families: how much each group of soft constraints had to give, in the unit given. ``cop_now_m`` is the
# CoP of the interval that starts now (beyond it the foot tips at once), ``cop_m`` that of later intervals.
SLACKS = ("cop_now_m", "cop_m", "capture_m", "reach")
# Large so that slack is used only when nothing else works; the CoP now gives last. One slack covers a family's
# rows over the whole horizon, so the penalty is exact only above the sum of their multipliers, measured up to 9e5
# after large pushes: there a plan may take a few mm of CoP slack it could avoid (tests/test_mpc.py, issue 4).
_SLACK_LINEAR_WEIGHT = 1e5
_SLACK_QUADRATIC_WEIGHT = 1e3
_SLACK_PRIORITY = {"cop_now_m": 100.0}
_INFINITY = 1e20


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

    @property
    def node0_rows(self) -> list[tuple[int, str, float]]:
        return self.node_rows[0]

    def current_corrections(
        self, pendulum: ReconfigurablePendulum, q, dq, deviation, external_force_n: float = 0.0, servo_acceleration=None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Rows and bound shifts that make the first interval's constraints exact in the actual state.

        The rows are linearised about standing at rest; at the first node the actual state is known, so the
        parts of the inverse dynamics and of the ground reaction that do not depend on the accelerations
        (gravity at the actual lean, Coriolis and centrifugal terms, a horizontal force ``external_force_n``
        known to act now at the CoM's height, and the accelerations ``servo_acceleration`` (4,) that a servo
        holding the frozen coordinates adds to the plan's) are evaluated exactly and the difference to the
        linear model moves the bounds. ``deviation`` is the free-coordinate deviation δz of the state.
        """
        params = pendulum.params
        servo = np.zeros(4) if servo_acceleration is None else servo_acceleration
        generalised = pendulum.bias(q, dq) + pendulum.mass_matrix(q) @ servo
        if external_force_n:
            generalised = generalised - pendulum.push_forces(q, external_force_n, pendulum.com(q)[1])
        exact_inputs = ACTUATION_INVERSE @ generalised
        input_error = exact_inputs - (self.input_constant + self.input_from_state @ deviation)
        drift1, drift2 = pendulum.accelerations(q, dq, servo)
        reaction_error = params.m1_kg * drift1 + params.m2_kg * drift2  # beyond m g, with no planned acceleration
        reaction_error[0] -= external_force_n
        indices = np.empty(len(self.node0_rows), dtype=int)
        shifts = np.empty(len(self.node0_rows))
        for i, (row, kind, value) in enumerate(self.node0_rows):
            indices[i] = row
            if kind == "cop":
                shifts[i] = -input_error[0] - params.ankle_height_m * reaction_error[0] - value * reaction_error[1]
            else:
                shifts[i] = input_error[int(value)]
        return indices, shifts

    def predicted_corrections(
        self, pendulum: ReconfigurablePendulum, q_nodes: np.ndarray, dq_nodes: np.ndarray, ddq_nodes: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bound shifts that make the rows of nodes 1..N-1 exact along a predicted trajectory.

        The linearised rows are wrong far from standing (the trunk bent by 0.3 rad changes the inertia and the
        gravity torques by tens of percent). Evaluating, at each node, the exact inverse dynamics and ground
        reaction along a trajectory the next plan will stay close to (the previous plan, moved on by the time
        since) and moving the bounds by their difference to the linear model makes the constraints exact on
        that trajectory, a real-time iteration on the constraints' values. ``*_nodes`` are (N-1, 4) arrays of
        the coordinates, rates and accelerations at nodes 1..N-1.
        """
        params = pendulum.params
        q, dq, ddq = q_nodes.T, dq_nodes.T, ddq_nodes.T
        mass = mass_matrix_rows(params, q, np)
        bias = bias_terms(params, q, dq, np)
        generalised = [sum(mass[i][j] * ddq[j] for j in range(4)) + bias[i] for i in range(4)]
        exact_inputs = ACTUATION_INVERSE @ np.array(generalised)  # (4, nodes)
        deviation = (q_nodes - self.nominal_q) @ self.projection.T  # (nodes, n_free)
        accelerations = ddq_nodes @ self.projection.T
        linear_inputs = (self.input_constant[:, None] + self.input_from_state @ deviation.T
                         + self.input_from_acceleration @ accelerations.T)  # fmt: skip
        input_error = exact_inputs - linear_inputs
        first, second = mass_accelerations(params, q, dq, ddq, np)
        linear_reaction = self.reaction_from_acceleration @ accelerations.T
        reaction_error = [params.m1_kg * first[i] + params.m2_kg * second[i] - linear_reaction[i] for i in (0, 1)]
        indices, shifts = [], []
        for node, rows in enumerate(self.node_rows[1:]):
            for row, kind, value in rows:
                indices.append(row)
                if kind == "cop":
                    shifts.append(-input_error[0, node] - params.ankle_height_m * reaction_error[0][node]
                                  - value * reaction_error[1][node])  # fmt: skip
                else:
                    shifts.append(input_error[int(value), node])
        return np.array(indices, dtype=int), np.array(shifts)

    def current_rows(self, pendulum: ReconfigurablePendulum, q) -> tuple[np.ndarray, np.ndarray]:
        """The first interval's rows of C evaluated with the inertia and Jacobians at ``q`` instead of standing.

        Returns the row indices and their coefficients on the first interval's accelerations (rows x n_free):
        together with :meth:`current_corrections` they make the first interval's constraints exact.
        """
        params = pendulum.params
        selection = self.selection
        input_rows = ACTUATION_INVERSE @ pendulum.mass_matrix(q) @ selection
        j1, j2 = pendulum.jacobians(q)
        reaction = (params.m1_kg * j1 + params.m2_kg * j2) @ selection
        moment = -input_rows[0] - params.ankle_height_m * reaction[0]
        indices = np.empty(len(self.node0_rows), dtype=int)
        coefficients = np.empty((len(self.node0_rows), selection.shape[1]))
        for i, (row, kind, value) in enumerate(self.node0_rows):
            indices[i] = row
            coefficients[i] = moment - value * reaction[1] if kind == "cop" else input_rows[int(value)]
        return indices, coefficients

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
) -> CondensedProblem:
    """Condense the QP of ``strategy`` about the standing pendulum ``nominal_q`` (at rest)."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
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
    cop_low, cop_high = limits.cop_range_m[0] + cop_margin_m, limits.cop_range_m[1] - cop_margin_m
    if not cop_low < cop_high:
        raise ValueError(f"cop_margin_m = {cop_margin_m} leaves no support in {limits.cop_range_m}")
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
    input_rows = [(0, limits.ankle_torque_max_nm), (1, limits.hip_torque_max_nm)] if strategy != "ankle" else [
        (0, limits.ankle_torque_max_nm)]  # fmt: skip
    if strategy == "full":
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
                # gives only as a last resort (and it is evaluated at the actual state, see current_corrections).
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
        node_rows=node_rows,
    )  # fmt: skip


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
