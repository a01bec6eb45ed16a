"""Compiled numeric kernels of the robot loop (:mod:`dipmpc.ik`, :mod:`dipmpc.controller`, the MPC's dynamics).

A control tick is a few dozen small matrix operations. Written in NumPy each costs a microsecond or two of Python and
NumPy dispatch, far more than its arithmetic, and over a 1 kHz loop they add up to most of the tick. These kernels
do the same arithmetic as one compiled call each (Numba, LLVM), on the arrays Pinocchio fills: the IK's QP, its box
and its closed-form active-set step; the acceleration QP; the feed-forward's contact split; a plan's sub-CoM
targets for the ticks until the next plan; the pendulum's dynamics along the MPC's horizon.

Numba compiles a kernel the first time it is called and caches the machine code on disk: next to this file, or in
``NUMBA_CACHE_DIR`` (by default a ``dipmpc/numba`` folder in the user's cache directory where the package's own
folder cannot be written). The first run on a machine spends some seconds compiling; later ones load the cache.
Compiled code can catch exceptions only as ``Exception``: a singular linear system is caught so.
"""

from __future__ import annotations

import os
from pathlib import Path

if "NUMBA_CACHE_DIR" not in os.environ and not os.access(Path(__file__).parent, os.W_OK):
    # A read-only install (a system site-packages): cache where the user can write, not nowhere.
    user_cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    os.environ["NUMBA_CACHE_DIR"] = str(user_cache / "dipmpc" / "numba")

import numpy as np
from numba import njit

from .mapping import planar_sub_coms

# The inverse map of one plane, compiled for planned_sub_coms: one formula, in dipmpc.mapping.
_planar_sub_coms = njit(cache=True)(planar_sub_coms)


@njit(cache=True)
def ik_tick(
    rows, columns, to_base, mixing, posture_step, posture_weight, lm_damping, positions, step_bound, lower_position,
    upper_position, held, at_high, tolerance, attempts, closed_form, task_sqrt_weights, hessian, gradient, equality,
    equality_target, low, high, base, tasks, task_targets, step, base_step, residuals,
):
    """One IK tick's QP (:func:`ik_qp_terms`), its box, and, with ``closed_form``, its solution by
    :func:`closed_form_step` and what follows from it (:func:`ik_step_result`), in one call.

    ``positions`` (n,) are the free joints' positions, ``step_bound`` their ``|Δq|`` bounds (velocity limit times
    the tick), ``lower_position`` and ``upper_position`` their limits: the box bounds each ``Δq`` by both.
    ``held, at_high`` are the previous tick's held joints. The QP's terms, its box,
    the step and the base's step and the residuals are written into the arrays passed after
    ``task_sqrt_weights`` (preallocated: nothing is returned but whether the closed form found the optimum, and its
    held joints).
    """
    terms = ik_qp_terms(rows, columns, to_base, mixing, posture_step, posture_weight, lm_damping)
    hessian[:], gradient[:], equality[:], equality_target[:], base[:], tasks[:], task_targets[:] = terms
    # Clamping the room to the limits at zero lets a joint found outside its limits stay or move back, never
    # further out, and keeps Δq = 0 feasible.
    for i in range(positions.size):
        low[i] = max(-step_bound[i], min(lower_position[i] - positions[i], 0.0))
        high[i] = min(step_bound[i], max(upper_position[i] - positions[i], 0.0))
    if not closed_form:
        return False, held, at_high
    found, solution, held, at_high = closed_form_step(
        hessian, gradient, equality, equality_target, low, high, held, at_high, tolerance, attempts
    )
    if found:
        step[:] = solution
        base_step[:], residuals[:] = ik_step_result(base, tasks, task_targets, solution, task_sqrt_weights)
    return found, held, at_high


@njit(cache=True)
def ik_qp_terms(rows, columns, to_base, mixing, posture_step, posture_weight, lm_damping):
    """The IK's QP in the free joints' step, from its rows (see ``WholeBodyIK.solve``).

    Args:
        rows: The 21 rows (whole CoM, upper CoM, trunk, left sole, right sole) over the columns base (6), joints,
            and last the rows' desired change: 21 x (nv + 1).
        columns: The free joints' columns of ``rows`` followed by the last one (n + 1,).
        to_base: Left-sole-to-base adjoint, ``B_L⁻¹`` (6 x 6).
        mixing: Maps rows 0-8 onto the weighted tasks (9 x 9).
        posture_step: The free joints' ``q_standing ⊖ q`` (n,).
        posture_weight, lm_damping: The posture weight and the Levenberg-Marquardt damping per unit of task cost.

    Returns:
        ``(hessian (n x n), gradient (n,), equality (6 x n), equality_target (6,), base (6 x (n + 1)), tasks
        (9 x n), task_targets (9,))``: the base's step is ``base[:, -1] - base[:, :-1] @ x`` for a joint step ``x``.
    """
    augmented = np.ascontiguousarray(rows[:, columns])
    base = to_base @ np.ascontiguousarray(augmented[9:15])
    reduced = augmented - np.ascontiguousarray(rows[:, :6]) @ base
    n = columns.size - 1
    weighted = mixing @ np.ascontiguousarray(reduced[0:9])
    tasks = np.ascontiguousarray(weighted[:, :n])
    task_targets = weighted[:, n].copy()
    hessian = tasks.T @ tasks
    diagonal = posture_weight + lm_damping * (task_targets @ task_targets)
    for i in range(n):
        hessian[i, i] += diagonal
    gradient = -(tasks.T @ task_targets) - posture_weight * posture_step
    equality = np.ascontiguousarray(reduced[15:21, :n])
    equality_target = reduced[15:21, n].copy()
    return hessian, gradient, equality, equality_target, base, tasks, task_targets


@njit(cache=True)
def closed_form_step(hessian, gradient, equality, equality_target, low, high, held, at_high, tolerance, attempts):
    """The QP's exact solution by a short primal-dual active-set search (see ``WholeBodyIK._closed_form_step``).

    Returns ``(found, step, held, at_high)``: whether it found the optimum within ``attempts`` KKT systems, the
    step (n,), and the joints held at a bound (int indices; ``at_high`` where at the upper one).
    """
    n = hessian.shape[0]
    no_held, no_high = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_)
    for attempt in range(attempts):
        size = n + 6 + held.size
        system = np.zeros((size, size))
        system[:n, :n] = hessian
        system[:n, n : n + 6] = equality.T
        system[n : n + 6, :n] = equality
        right = np.empty(size)
        right[:n] = -gradient
        right[n : n + 6] = equality_target
        bounds = np.empty(held.size)
        for k in range(held.size):
            bounds[k] = high[held[k]] if at_high[k] else low[held[k]]
            system[n + 6 + k, held[k]] = 1.0
            system[held[k], n + 6 + k] = 1.0
            right[n + 6 + k] = bounds[k]
        try:
            solution = np.linalg.solve(system, right)
        except Exception:  # noqa: BLE001 singular: a straight leg, or a held joint that the equality pins too
            return False, np.zeros(n), held, at_high
        step = solution[:n].copy()
        # Comparisons with NaN are false: a non-finite step is never inside.
        inside = (step > low) & (step < high)
        pushing = np.empty(held.size, dtype=np.bool_)
        for k in range(held.size):
            inside[held[k]] = True  # held joints are judged by their multipliers
            multiplier = solution[n + 6 + k]
            pushing[k] = multiplier >= -tolerance if at_high[k] else multiplier <= tolerance
        if inside.all() and pushing.all():
            for k in range(held.size):
                step[held[k]] = bounds[k]  # exactly on the bound, not a rounding off it
            return True, step, held, at_high
        if attempt == 0 and held.size:
            # The previous tick's set no longer fits: start again from the problem without the box.
            held, at_high = no_held, no_high
            continue
        # Next guess: keep the held joints that push, add the ones that left the box at the bound they crossed.
        leaving = np.flatnonzero(~inside)
        held = np.concatenate((held[pushing], leaving))
        at_high = np.concatenate((at_high[pushing], step[leaving] >= high[leaving]))
    return False, np.zeros(n), held, at_high


@njit(cache=True)
def acceleration_solve(
    tasks, soles, columns, task_weights, regularisation, posture_weight, v, com_terms, upper_rotation, com_gains,
    trunk_terms, trunk_stiffness, trunk_damping, posture_difference, posture_stiffness, posture_damping, sole_drifts,
):
    """The acceleration QP's targets and KKT solution (see ``WholeBodyIK.accelerations``).

    Args:
        tasks: Lower-CoM, upper-CoM and trunk Jacobians (9 x nv); ``soles`` the two soles' (12 x nv).
        columns: The variables' columns of v: the base and the free joints (m,).
        task_weights: Per task row (9,); ``regularisation`` per variable (m,); ``posture_weight``.
        v: The velocity (nv).
        com_terms: Rows (10 x 3): the whole-body CoM's drift (world frame) and the upper CoM's (in the frame
            ``upper_rotation`` turns into the world's), the lower and upper CoM accelerations asked for, the
            positions and the rates they should have, and their actual positions (the rates come from
            ``tasks @ v``): ``drift_com, drift_upper, acc_lower, acc_upper, ref_lower, ref_upper, rate_lower,
            rate_upper, now_lower, now_upper``.
        com_gains: ``(stiffness, damping, lower_from_com, lower_from_upper)``: the pull onto the references
            (1/s², 1/s) and the masses' ratios that give the lower CoM from the whole and the upper.
        trunk_terms: Rows (3 x 3): the trunk's orientation error (rad), angular velocity and drift, trunk frame.
        trunk_stiffness, trunk_damping, posture_stiffness, posture_damping: The PD gains (1/s², 1/s).
        posture_difference: ``q_standing ⊖ q`` of the joints (nv - 6,).
        sole_drifts: The soles' ``J̇ v`` (12,).

    Returns:
        The m accelerations, or NaNs when the KKT system is singular.
    """
    stiffness, damping, lower_from_com, lower_from_upper = com_gains[0], com_gains[1], com_gains[2], com_gains[3]
    rates = tasks[0:6] @ v
    upper_drifts = upper_rotation @ com_terms[1]
    targets = np.empty(9)
    for axis in range(3):
        upper_drift = upper_drifts[axis]
        lower_drift = lower_from_com * com_terms[0, axis] - lower_from_upper * upper_drift
        targets[axis] = (com_terms[2, axis] - lower_drift + stiffness * (com_terms[4, axis] - com_terms[8, axis])
                         + damping * (com_terms[6, axis] - rates[axis]))  # fmt: skip
        targets[3 + axis] = (com_terms[3, axis] - upper_drift + stiffness * (com_terms[5, axis] - com_terms[9, axis])
                             + damping * (com_terms[7, axis] - rates[3 + axis]))  # fmt: skip
        targets[6 + axis] = (trunk_stiffness * trunk_terms[0, axis] - trunk_damping * trunk_terms[1, axis]
                             - trunk_terms[2, axis])  # fmt: skip
    m = columns.size
    variables = np.ascontiguousarray(tasks[:, columns])
    weighted = variables * task_weights.reshape(-1, 1)
    kkt = np.zeros((m + 12, m + 12))
    kkt[:m, :m] = variables.T @ weighted
    for i in range(m):
        kkt[i, i] += regularisation[i]
    constraint = np.ascontiguousarray(soles[:, columns])
    kkt[:m, m:] = constraint.T
    kkt[m:, :m] = constraint
    right = np.empty(m + 12)
    right[:m] = weighted.T @ targets
    # The posture pulls the joints only (the base's regularisation targets zero).
    for i in range(6, m):
        joint = columns[i] - 6
        right[i] += posture_weight * (posture_stiffness * posture_difference[joint] - posture_damping * v[6 + joint])
    right[m:] = -sole_drifts
    try:
        solution = np.linalg.solve(kkt, right)
    except Exception:  # noqa: BLE001 singular
        return np.full(m, np.nan)
    return solution[:m].copy()


@njit(cache=True)
def contact_split(dynamics, contact_base, sole_joint_columns_t, wrench_scale, share):
    """Joint torques and the two soles' wrenches that balance ``dynamics`` (see ``WholeBodyIK.feedforward``).

    ``dynamics`` (nv) is the inverse dynamics; ``contact_base`` (6 x 12) and ``sole_joint_columns_t`` (nv - 6 x 12)
    the soles' Jacobians' base and joint columns, transposed; ``wrench_scale`` (6,) weights a wrench's parts;
    ``share`` is the left foot's share of the weight. Returns ``(tau (nv - 6,), wrenches (12,))``, NaNs when the
    contact system is singular.
    """
    contact_base = np.ascontiguousarray(contact_base)
    weighting = np.empty(12)
    weighting[:6] = wrench_scale * share
    weighting[6:] = wrench_scale * (1.0 - share)
    try:
        total = np.linalg.solve((contact_base * weighting.reshape(1, -1)) @ contact_base.T, dynamics[:6].copy())
    except Exception:  # noqa: BLE001 singular
        return np.full(dynamics.size - 6, np.nan), np.full(12, np.nan)
    wrenches = weighting * (contact_base.T @ total)
    return dynamics[6:] - np.ascontiguousarray(sole_joint_columns_t) @ wrenches, wrenches


@njit(cache=True)
def ik_step_result(base, tasks, task_targets, joint_step, task_sqrt_weights):
    """The base's step (6,) for a joint step, and what the step leaves of the task errors, unweighted (9,)."""
    n = joint_step.size
    base_step = base[:, n] - np.ascontiguousarray(base[:, :n]) @ joint_step
    residuals = (task_targets - tasks @ joint_step) / task_sqrt_weights
    return base_step, residuals


@njit(cache=True)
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


@njit(cache=True)
def pendulum_forces_and_reaction(m1, m2, l1, gravity, inertia1, inertia2, q, dq, ddq):
    """The body of :func:`dipmpc.pendulum.forces_and_reaction` (see its docstring for the complex-number form),
    for ``k`` states given as (4, k) arrays: (6, k)."""
    count = q.shape[1]
    result = np.empty((6, count))
    for k in range(count):
        direction1, direction2 = np.exp(1j * q[0, k]), np.exp(1j * q[1, k])
        spin1, spin2 = dq[0, k], dq[1, k]
        turning1, turning2 = 1j * ddq[0, k] - spin1 * spin1, 1j * ddq[1, k] - spin2 * spin2
        mass1 = (ddq[2, k] + q[2, k] * turning1 + 2j * dq[2, k] * spin1) * direction1
        relative2 = (ddq[3, k] + q[3, k] * turning2 + 2j * dq[3, k] * spin2) * direction2
        mass2 = l1 * turning1 * direction1 + relative2
        reaction = m1 * mass1 + m2 * mass2
        in_rod1 = m1 * (mass1 + gravity) * np.conj(direction1)
        force2 = m2 * (mass2 + gravity)
        in_rod1_of_2, in_rod2 = force2 * np.conj(direction1), force2 * np.conj(direction2)
        result[0, k] = q[2, k] * in_rod1.imag + l1 * in_rod1_of_2.imag + inertia1 * ddq[0, k]
        result[1, k] = q[3, k] * in_rod2.imag + inertia2 * ddq[1, k]
        result[2, k] = in_rod1.real
        result[3, k] = in_rod2.real
        result[4, k] = reaction.imag
        result[5, k] = reaction.real
    return result
