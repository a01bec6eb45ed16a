r"""The template's true limit: the largest push any trajectory of the nonlinear pendulum recovers from.

A trajectory optimisation (CasADi, solved by IPOPT) over the same nonlinear pendulum, limits and frozen
coordinates as the MPC: the free coordinates' accelerations are piecewise constant on a fine grid, the state
follows them exactly, and the inputs come from the exact inverse dynamics under the push. It maximises the push
force subject to

- the centre of pressure inside the support and the ground pushing (never pulling), at both ends of every
  interval;
- the input limits (ankle and hip torques, mass-shift forces) and the reach ranges;
- coming back to the standing posture, at rest, by the end of the horizon. (Without the return, the optimum
  would end folded at the hips with the CoP on the toe: at rest, but not recovered.)

Whatever this finds is recoverable by the model; no controller of the model can do better than a global
optimum of it (IPOPT finds a local one, started from standing still).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .limits import PlanarLimits
from .mpc.problem import _SELECTIONS
from .pendulum import ACTUATION_INVERSE, PendulumParameters, bias_terms, mass_accelerations, mass_matrix_rows


@dataclass(frozen=True)
class OptimumResult:
    """The largest recoverable push found, and the trajectory that recovers from it."""

    force_n: float
    duration_s: float
    success: bool
    status: str
    time_s: np.ndarray
    q: np.ndarray
    cop_m: np.ndarray

    @property
    def impulse_ns(self) -> float:
        return self.force_n * self.duration_s


def largest_recoverable_push(
    params: PendulumParameters,
    limits: PlanarLimits,
    nominal_q,
    strategy: str,
    push_height_m: float,
    direction: float = 1.0,
    duration_s: float = 0.1,
    horizon_s: float = 3.0,
    dt_s: float = 0.02,
) -> OptimumResult:
    """Maximise the force of a ``duration_s`` push at ``push_height_m`` above the ankle point, in the plane's
    positive (``direction = 1``) or negative (``-1``) horizontal direction, that a trajectory recovers from."""
    try:
        import casadi
    except ImportError as error:  # pragma: no cover - casadi is in the test and bench extras
        raise ImportError("the offline optimum needs CasADi: pip install -e .[bench]") from error
    selection = _SELECTIONS[strategy]
    n = selection.shape[1]
    steps = int(round(horizon_s / dt_s))
    push_steps = int(round(duration_s / dt_s))
    q_star = np.asarray(nominal_q, dtype=float)
    on_rod1 = push_height_m <= params.l1_m * math.cos(q_star[0])
    # Scalar symbolic graph (SX): evaluating it and its exact Hessian is what IPOPT spends its time on.
    # Multiple shooting: states are variables too, tied by the (linear) double integrator, so that every
    # constraint involves one node only and the KKT system stays sparse.
    accelerations = casadi.SX.sym("a", n, steps)
    positions = casadi.SX.sym("z", n, steps + 1)
    rates = casadi.SX.sym("v", n, steps + 1)
    force = casadi.SX.sym("force")
    variables = casadi.vertcat(casadi.vec(accelerations), casadi.vec(positions), casadi.vec(rates), force)
    constraints, lower, upper, cops = [], [], [], []
    cop_low, cop_high = limits.cop_range_m
    weight = params.total_mass_kg * params.gravity_m_s2
    inputs_low = [-limits.ankle_torque_max_nm, -limits.hip_torque_max_nm, limits.force1_range_n[0], limits.force2_range_n[0]]
    inputs_high = [limits.ankle_torque_max_nm, limits.hip_torque_max_nm, limits.force1_range_n[1], limits.force2_range_n[1]]
    reach = limits.reach

    def bounded(low, expression, high):
        # Frozen coordinates make some constraints constant: nothing for the solver to do about them.
        if casadi.depends_on(expression, variables):
            constraints.append(expression)
            lower.append(low)
            upper.append(high)

    def node_constraints(z_node, rate_node, acceleration, push_force):
        q = [q_star[i] + casadi.dot(casadi.DM(selection[i]), z_node) for i in range(4)]
        dq = [casadi.dot(casadi.DM(selection[i]), rate_node) for i in range(4)]
        ddq = [casadi.dot(casadi.DM(selection[i]), acceleration) for i in range(4)]
        mass = mass_matrix_rows(params, q, casadi)
        bias = bias_terms(params, q, dq, casadi)
        push = _push_generalised_forces(params, q, push_force, push_height_m, on_rod1, casadi)
        generalised = [sum(mass[i][j] * ddq[j] for j in range(4)) + bias[i] - push[i] for i in range(4)]
        inputs = [sum(ACTUATION_INVERSE[i][j] * generalised[j] for j in range(4)) for i in range(4)]
        first, second = mass_accelerations(params, q, dq, ddq, casadi)
        reaction_h = params.m1_kg * first[0] + params.m2_kg * second[0] - push_force
        reaction_v = params.m1_kg * first[1] + params.m2_kg * second[1] + weight
        moment = -(inputs[0] + params.ankle_height_m * reaction_h)
        bounded(0.05 * weight, reaction_v, casadi.inf)
        bounded(0.0, moment - cop_low * reaction_v, casadi.inf)
        bounded(0.0, cop_high * reaction_v - moment, casadi.inf)
        for i in range(4):
            if not math.isinf(inputs_high[i]):
                bounded(inputs_low[i], inputs[i], inputs_high[i])
        bounded(reach.theta1_rad[0], q[0], reach.theta1_rad[1])
        bounded(reach.hip_angle_rad[0], q[1] - q[0], reach.hip_angle_rad[1])
        bounded(reach.k1[0], q[2] / params.l1_m, reach.k1[1])
        bounded(reach.k2[0], q[3] / params.l2_m, reach.k2[1])
        return moment / reaction_v

    for k in range(steps):
        acceleration, z, rate = accelerations[:, k], positions[:, k], rates[:, k]
        push_force = direction * force if k < push_steps else 0.0
        cops.append(node_constraints(z, rate, acceleration, push_force))
        node_constraints(positions[:, k + 1], rates[:, k + 1], acceleration, push_force)
        for i in range(n):
            for expression in (positions[i, k + 1] - z[i] - dt_s * rate[i] - 0.5 * dt_s**2 * acceleration[i],
                               rates[i, k + 1] - rate[i] - dt_s * acceleration[i]):  # fmt: skip
                constraints.append(expression)
                lower.append(0.0)
                upper.append(0.0)
    objective = -force + 1e-6 * casadi.sumsqr(accelerations)
    solver = casadi.nlpsol(
        "optimum", "ipopt", {"x": variables, "f": objective, "g": casadi.vertcat(*constraints)},
        {"print_time": False, "ipopt": {"print_level": 0, "max_iter": 3000, "tol": 1e-7, "sb": "yes"}},
    )  # fmt: skip
    lower_bounds = np.full(variables.numel(), -np.inf)
    upper_bounds = np.full(variables.numel(), np.inf)
    n_a = n * steps
    # Start and end at the standing posture, at rest.
    for start in (n_a, n_a + n * (steps + 1)):
        lower_bounds[start : start + n] = upper_bounds[start : start + n] = 0.0
    final_positions = n_a + n * steps
    final_rates = n_a + n * (steps + 1) + n * steps
    for start in (final_positions, final_rates):
        lower_bounds[start : start + n] = upper_bounds[start : start + n] = 0.0
    lower_bounds[-1] = 0.0
    initial = np.zeros(variables.numel())
    initial[-1] = 1.0
    result = solver(x0=initial, lbx=lower_bounds, ubx=upper_bounds, lbg=np.array(lower), ubg=np.array(upper))
    status = solver.stats()["return_status"]
    success = bool(solver.stats()["success"])
    solution = np.array(result["x"]).ravel()
    a = solution[:n_a].reshape(steps, n).T  # casadi.vec stacks column by column
    qs, zz, rr = [q_star.copy()], np.zeros(n), np.zeros(n)
    for k in range(steps):
        zz, rr = zz + dt_s * rr + 0.5 * dt_s**2 * a[:, k], rr + dt_s * a[:, k]
        qs.append(q_star + selection @ zz)
    cop_values = casadi.Function("cops", [variables], [casadi.vertcat(*cops)])(solution)
    return OptimumResult(
        force_n=float(solution[-1]) if success else 0.0,
        duration_s=duration_s,
        success=success,
        status=status,
        time_s=dt_s * np.arange(steps + 1),
        q=np.array(qs),
        cop_m=np.array(cop_values).ravel(),
    )


def _push_generalised_forces(params, q, force, height_m, on_rod1, lib):
    """Generalised forces of a horizontal force at ``height_m`` on the rods (the material point, as in
    :meth:`~dipmpc.pendulum.ReconfigurablePendulum.point_jacobian`)."""
    theta1, theta2 = q[0], q[1]
    if on_rod1:
        distance = height_m / lib.cos(theta1)
        return [distance * lib.cos(theta1) * force, 0.0, 0.0, 0.0]
    distance = (height_m - params.l1_m * lib.cos(theta1)) / lib.cos(theta2)
    return [params.l1_m * lib.cos(theta1) * force, distance * lib.cos(theta2) * force, 0.0, 0.0]
