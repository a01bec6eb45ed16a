"""Compiled arithmetic of the whole-body layer: the IK's and the acceleration QP's ticks (:mod:`dipmpc.wholebody.ik`).

A control tick is a few dozen small matrix operations. Written in NumPy each costs a microsecond or two of Python and
NumPy dispatch, far more than its arithmetic, and over a 1 kHz loop they add up to most of the tick. These kernels
do the same arithmetic as one compiled call each (see :mod:`dipmpc.jit`), on the arrays Pinocchio fills: the IK's QP,
its box, its task errors (``log3``, ``log6``) and its closed-form active-set step; the acceleration QP; the
feed-forward's contact split; the frame Jacobians and sub-CoM kinematics they share.

Both QPs of a tick have the same shape: a floating base that the left sole's constraint fixes given the joints
(:func:`_through_left_sole`), then a Hessian that is a damping plus a few task rows, under six equality rows (the
right sole). :func:`low_rank_equality_qp` solves that by the Woodbury identity, with two Cholesky factorisations
of at most 15 x 15, where a dense KKT system of 40 to 50 unknowns would take an LU each (measured alone: the IK tick
19 -> 13 µs, the acceleration QP 22 -> 11 µs).

"""

from __future__ import annotations

import numpy as np

from ..jit import njit


@njit
def ik_tick(
    rows, changes, com_from_sub_coms, placements, joint_jacobians, supports, frame_rows, columns, mixing, posture_step,
    posture_weight, lm_damping, positions, step_bound, lower_position, upper_position, held, at_high, tolerance,
    attempts, closed_form, task_sqrt_weights, hessian, gradient, equality, equality_target, low, high, base, tasks,
    task_targets, step, base_step, residuals, foot_error,
):
    """One IK tick's QP (:func:`ik_qp_terms`), its box, and, with ``closed_form``, its solution by
    :func:`closed_form_step` and what follows from it (:func:`ik_step_result`), in one call.

    ``changes`` (2 x 3, m) are the lower and upper CoMs' desired changes over the tick: the whole CoM's, from the
    sub-CoMs' mass shares ``com_from_sub_coms`` (2,), and the upper CoM's go into the last column of ``rows`` (rows
    0-2 and 3-5). ``placements`` are the trunk's, the left sole's and the right sole's placements and their
    references (6 x 4 x 4 homogeneous matrices, in that order, the trunk's translations unused): their errors, the
    rotation vector of ``R_trunkᵀ R_reference`` and ``log6(M_sole⁻¹ M_reference)``, are written into the last
    column of ``rows`` (rows 6-8, 9-14 and 15-20), and the larger of the soles' translation errors (m) into
    ``foot_error`` (1,). Their local Jacobians (:func:`frame_jacobian`, from ``joint_jacobians`` and the three
    frames' ``supports``) go into the same rows, through ``frame_rows`` (3 x 6 x nv, a buffer). ``positions`` (n,)
    are the free joints' positions, ``step_bound`` their ``|Δq|`` bounds (velocity limit times the tick),
    ``lower_position`` and ``upper_position`` their limits: the box bounds each ``Δq`` by both. ``held, at_high``
    are the previous tick's held joints. The QP's terms, its box, the step and the base's step and the residuals
    are written into the arrays passed after ``task_sqrt_weights`` (preallocated: nothing is returned but whether
    the closed form found the optimum, and its held joints). The dense Hessian, which only ProxQP needs, is written
    only when the closed form did not answer.
    """
    last = rows.shape[1] - 1
    for frame in range(3):
        frame_jacobian(joint_jacobians, placements[2 * frame], supports[frame], True, frame_rows[frame])
    rows[6:9, :last] = frame_rows[0, 3:6]
    rows[9:15, :last] = frame_rows[1]
    rows[15:21, :last] = frame_rows[2]
    rows[0:3, last] = com_from_sub_coms[0] * changes[0] + com_from_sub_coms[1] * changes[1]
    rows[3:6, last] = changes[1]
    trunk_t = np.ascontiguousarray(placements[0, :3, :3].T)
    trunk_reference = np.ascontiguousarray(placements[1, :3, :3])
    rows[6:9, last] = rotation_log(trunk_t @ trunk_reference)
    for sole in range(2):
        error = placement_error(placements[2 + 2 * sole], placements[3 + 2 * sole])
        rows[9 + 6 * sole : 15 + 6 * sole, last] = error
        size = np.sqrt(error[0] ** 2 + error[1] ** 2 + error[2] ** 2)
        foot_error[0] = size if sole == 0 else max(foot_error[0], size)
    terms = ik_qp_terms(rows, columns, mixing, posture_step, posture_weight, lm_damping)
    damping, gradient[:], equality[:], equality_target[:], base[:], tasks[:], task_targets[:] = terms
    # Clamping the room to the limits at zero lets a joint found outside its limits stay or move back, never
    # further out, and keeps Δq = 0 feasible.
    for i in range(positions.size):
        low[i] = max(-step_bound[i], min(lower_position[i] - positions[i], 0.0))
        high[i] = min(step_bound[i], max(upper_position[i] - positions[i], 0.0))
    if closed_form:
        found, solution, held, at_high = closed_form_step(
            tasks, damping, gradient, equality, equality_target, low, high, held, at_high, tolerance, attempts
        )
        if found:
            step[:] = solution
            base_step[:], residuals[:] = ik_step_result(base, tasks, task_targets, solution, task_sqrt_weights)
            return True, held, at_high
    hessian[:] = tasks.T @ tasks
    for i in range(hessian.shape[0]):
        hessian[i, i] += damping
    return False, held, at_high


@njit
def rotation_log(rotation):
    """The rotation vector (3,, rad) of a rotation matrix: Pinocchio's ``log3``, in compiled code.

    Near zero and near π the usual ``θ / (2 sin θ)`` formula loses its digits: there its series, and the axis from
    the matrix's symmetric part.
    """
    skew = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    cosine = min(max(0.5 * (rotation[0, 0] + rotation[1, 1] + rotation[2, 2] - 1.0), -1.0), 1.0)
    # |skew| = 2 sin θ: the angle from both its sine and cosine keeps its digits at every angle.
    angle = np.arctan2(0.5 * np.sqrt(skew @ skew), cosine)
    if angle < 1e-4:
        return (0.5 + angle * angle / 12.0) * skew
    if angle < np.pi - 1e-3:
        return (0.5 * angle / np.sin(angle)) * skew
    # Near π: the axis from R + Rᵀ = 2 cos θ I + 2 (1 - cos θ) a aᵀ, its sign from the skew part.
    axis = np.empty(3)
    largest = 0
    for i in range(3):
        axis[i] = np.sqrt(max((rotation[i, i] - cosine) / (1.0 - cosine), 0.0))
        if axis[i] > axis[largest]:
            largest = i
    if skew[largest] < 0.0:
        axis[largest] = -axis[largest]
    for i in range(3):
        if i != largest:
            axis[i] = (rotation[i, largest] + rotation[largest, i]) / (2.0 * (1.0 - cosine) * axis[largest])
    return angle * axis


@njit
def placement_error(placement, reference):
    """``log6(M⁻¹ M_reference)`` of two placements (4 x 4 homogeneous matrices): the twist (6,, linear then angular;
    m and rad) that moves ``M`` onto the reference in one unit of time, Pinocchio's ``log6`` in compiled code."""
    rotation_t = np.ascontiguousarray(placement[:3, :3].T)
    relative_rotation = rotation_t @ np.ascontiguousarray(reference[:3, :3])
    relative_translation = rotation_t @ (reference[:3, 3] - placement[:3, 3])
    angular = rotation_log(relative_rotation)
    angle_sq = angular @ angular
    angle = np.sqrt(angle_sq)
    # V⁻¹ = I - [ω]/2 + c [ω]², c = (1 - θ sin θ / (2 (1 - cos θ))) / θ², whose series is 1/12 + θ²/720.
    if angle < 1e-3:
        coefficient = 1.0 / 12.0 + angle_sq / 720.0
    else:
        coefficient = (1.0 - angle * np.sin(angle) / (2.0 * (1.0 - np.cos(angle)))) / angle_sq
    cross = np.cross(angular, relative_translation)
    twist = np.empty(6)
    twist[:3] = relative_translation - 0.5 * cross + coefficient * np.cross(angular, cross)
    twist[3:] = angular
    return twist


@njit
def frame_jacobian(joint_jacobians, placement, support, local, out):
    """A frame's Jacobian from the joints' (Pinocchio's ``data.J``: 6 x nv, each column the spatial velocity at
    the world's origin, linear then angular), as ``pin.getFrameJacobian`` gives it.

    ``placement`` is the frame's (4 x 4), ``support`` (nv,) marks the columns of the joints that move it. The
    velocity of the frame's origin is ``v + ω x p``; with ``local`` it and ``ω`` are in the frame's axes (``LOCAL``),
    else in the world's (``LOCAL_WORLD_ALIGNED``). Written into ``out`` (6 x nv).
    """
    px, py, pz = placement[0, 3], placement[1, 3], placement[2, 3]
    for column in range(joint_jacobians.shape[1]):
        if not support[column]:
            for row in range(6):
                out[row, column] = 0.0
            continue
        wx, wy, wz = joint_jacobians[3, column], joint_jacobians[4, column], joint_jacobians[5, column]
        linear = (joint_jacobians[0, column] + wy * pz - wz * py, joint_jacobians[1, column] + wz * px - wx * pz,
                  joint_jacobians[2, column] + wx * py - wy * px)  # fmt: skip
        angular = (wx, wy, wz)
        for axis in range(3):
            if local:
                out[axis, column] = (placement[0, axis] * linear[0] + placement[1, axis] * linear[1]
                                     + placement[2, axis] * linear[2])  # fmt: skip
                out[3 + axis, column] = (placement[0, axis] * angular[0] + placement[1, axis] * angular[1]
                                         + placement[2, axis] * angular[2])  # fmt: skip
            else:
                out[axis, column] = linear[axis]
                out[3 + axis, column] = angular[axis]


@njit
def ik_qp_terms(rows, columns, mixing, posture_step, posture_weight, lm_damping):
    """The IK's QP in the free joints' step, from its rows (see ``WholeBodyIK.solve``).

    Args:
        rows: The 21 rows (whole CoM, upper CoM, trunk, left sole, right sole) over the columns base (6), joints,
            and last the rows' desired change: 21 x (nv + 1).
        columns: The free joints' columns of ``rows`` followed by the last one (n + 1,).
        mixing: Maps rows 0-8 onto the weighted tasks (9 x 9).
        posture_step: The free joints' ``q_standing ⊖ q`` (n,).
        posture_weight, lm_damping: The posture weight and the Levenberg-Marquardt damping per unit of task cost.

    Returns:
        ``(damping, gradient (n,), equality (6 x n), equality_target (6,), base (6 x (n + 1)), tasks (9 x n),
        task_targets (9,))``: the Hessian is ``tasksᵀ tasks + damping I``, and the base's step is
        ``base[:, -1] - base[:, :-1] @ x`` for a joint step ``x``.
    """
    base, reduced = _through_left_sole(np.ascontiguousarray(rows[:, :6]), np.ascontiguousarray(rows[:, columns]), 9)
    n = columns.size - 1
    weighted = mixing @ np.ascontiguousarray(reduced[0:9])
    tasks = np.ascontiguousarray(weighted[:, :n])
    task_targets = weighted[:, n].copy()
    damping = posture_weight + lm_damping * (task_targets @ task_targets)
    gradient = -(tasks.T @ task_targets) - posture_weight * posture_step
    equality = np.ascontiguousarray(reduced[15:21, :n])
    equality_target = reduced[15:21, n].copy()
    return damping, gradient, equality, equality_target, base, tasks, task_targets


@njit
def closed_form_step(
    tasks, damping, gradient, equality, equality_target, low, high, held, at_high, tolerance, attempts
):
    """The exact solution of the IK's QP by a short primal-dual active-set search (see
    ``WholeBodyIK._closed_form_step``): ``min ½ xᵀ (tasksᵀ tasks + damping I) x + gradientᵀ x`` subject to
    ``equality x = equality_target`` and ``low <= x <= high``: :func:`active_set_qp` with no inequality rows.
    Returns ``(found, step, held, at_high)``."""
    no_rows, no_bounds = np.zeros((0, gradient.size)), np.zeros(0)
    no_active, no_high = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_)
    found, step, held, at_high, _, _ = active_set_qp(
        tasks, damping, gradient, equality, equality_target, low, high, no_rows, no_bounds, no_bounds, held, at_high,
        no_active, no_high, tolerance, attempts,
    )
    return found, step, held, at_high


@njit
def active_set_qp(
    tasks, damping, gradient, equality, equality_target, low, high, rows, row_low, row_high, held, at_high, active,
    active_high, tolerance, attempts,
):
    """``min ½ xᵀ (tasksᵀ tasks + damping I) x + gradientᵀ x`` subject to ``equality x = equality_target``,
    ``low <= x <= high`` and ``row_low <= rows x <= row_high``, exactly, by a short primal-dual active-set search.

    Each guess holds some variables at a bound (``held``, ``at_high`` where at the upper one) and some rows at a bound
    (``active``, ``active_high``): what is left is an equality-constrained QP in the other variables, whose Hessian is
    still ``damping I`` plus the tasks' few rows, which :func:`low_rank_equality_qp` solves without forming it. The
    guess is the optimum of the whole convex QP when every free variable and every other row is inside its bounds and
    every held variable's and active row's multiplier pushes against its bound (to ``tolerance``): the KKT
    conditions. The search starts from the given guess (the previous tick's), releasing what pulls away from its bound
    and holding what crossed one; after half the ``attempts``, from none, the same way; after ``attempts`` guesses it
    gives up.
    Returns ``(found, x, held, at_high, active, active_high)``.
    """
    n = gradient.size
    no_held, no_high = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_)
    k = equality.shape[0]
    started_warm = held.size > 0 or active.size > 0
    for attempt in range(attempts):
        is_free = np.ones(n, dtype=np.bool_)
        x = np.zeros(n)
        for i in range(held.size):
            is_free[held[i]] = False
            x[held[i]] = high[held[i]] if at_high[i] else low[held[i]]
        free = np.flatnonzero(is_free)
        # The equality rows, then the active inequality rows at their bounds.
        count = k + active.size
        constraint = np.empty((count, n))
        target = np.empty(count)
        constraint[:k] = equality
        target[:k] = equality_target
        for i in range(active.size):
            constraint[k + i] = rows[active[i]]
            target[k + i] = row_high[active[i]] if active_high[i] else row_low[active[i]]
        free_tasks = np.ascontiguousarray(tasks[:, free])
        free_constraint = np.ascontiguousarray(constraint[:, free])
        # The held variables' part of the cost's slope and of the constraints, moved to the free variables' side.
        held_tasks = tasks @ x
        linear = -(gradient[free] + free_tasks.T @ held_tasks)
        solved, free_x, multipliers = low_rank_equality_qp(
            damping, free_tasks, linear, free_constraint, target - constraint @ x
        )
        if not solved:  # dependent constraints (a straight leg, a held variable the equality pins too)
            return False, np.zeros(n), held, at_high, active, active_high
        x[free] = free_x
        # Comparisons with NaN are false: a non-finite solution is never inside.
        inside = (x > low) & (x < high)
        pushing = np.empty(held.size, dtype=np.bool_)
        if held.size:
            # A held variable's multiplier z closes its row of the stationarity H x + g + Cᵀ y + z = 0.
            stationarity = damping * x + tasks.T @ (tasks @ x) + gradient + constraint.T @ multipliers
            for i in range(held.size):
                inside[held[i]] = True  # held variables are judged by their multipliers
                multiplier = -stationarity[held[i]]
                pushing[i] = multiplier >= -tolerance if at_high[i] else multiplier <= tolerance
        # An active row at its upper bound must be held there by a multiplier >= 0, at its lower one by one <= 0.
        holding = np.empty(active.size, dtype=np.bool_)
        for i in range(active.size):
            multiplier = multipliers[k + i]
            holding[i] = multiplier >= -tolerance if active_high[i] else multiplier <= tolerance
        values = rows @ x
        is_active = np.zeros(rows.shape[0], dtype=np.bool_)
        for i in range(active.size):
            is_active[active[i]] = True
        within = (values >= row_low - 1e-9 * (1.0 + np.abs(row_low))) & (values <= row_high + 1e-9 * (1.0 + np.abs(row_high)))
        within |= is_active
        if inside.all() and pushing.all() and within.all() and holding.all():
            return True, x, held, at_high, active, active_high
        if started_warm and attempt == attempts // 2 - 1:
            # Half the attempts from the previous tick's guess did not find the optimum: the other half from the
            # problem without the inequalities. (Starting over at once lost the optimum of a sole that a push
            # unloads, twenty generators at zero, which a few changes to the previous guess find.)
            held, at_high = no_held, no_high
            active, active_high = no_held, no_high
            continue
        # Next guess: keep what pushes, add what crossed a bound at the bound it crossed.
        leaving = np.flatnonzero(~inside)
        held = np.concatenate((held[pushing], leaving))
        at_high = np.concatenate((at_high[pushing], x[leaving] >= high[leaving]))
        crossing = np.flatnonzero(~within)
        active = np.concatenate((active[holding], crossing))
        active_high = np.concatenate((active_high[holding], values[crossing] > row_high[crossing]))
    return False, np.zeros(n), held, at_high, active, active_high


@njit
def _through_left_sole(base_columns, rest, left):
    """Eliminate the floating base's six variables through the left sole's rows.

    Each row ``i`` reads ``base_columns[i] @ a_b + rest[i, :-1] @ a_j = rest[i, -1]`` (base and joint variables, and
    the right-hand side); rows ``left .. left + 5`` are the left sole's, which fix the base's variables given the
    joints': ``a_b = elimination[:, -1] - elimination[:, :-1] @ a_j``. Returns ``(elimination (6 x (n + 1)),
    reduced (r x (n + 1)))``, the rows in the joints alone (the left sole's become zero).
    """
    elimination = _base_block_inverse(base_columns[left : left + 6]) @ np.ascontiguousarray(rest[left : left + 6])
    return elimination, rest - base_columns @ elimination


@njit
def _base_block_inverse(block):
    """The inverse of a frame Jacobian's free-flyer columns (6 x 6).

    With the base's velocity in its own frame, those columns are ``[[A, B], [0, A]]`` with ``A`` a rotation, in the
    frame's local axes (an adjoint) or its world-aligned ones alike; their inverse is
    ``[[Aᵀ, -Aᵀ B Aᵀ], [0, Aᵀ]]``.
    """
    transposed = np.ascontiguousarray(block[0:3, 0:3].T)
    inverse = np.zeros((6, 6))
    inverse[0:3, 0:3] = transposed
    inverse[3:6, 3:6] = transposed
    inverse[0:3, 3:6] = -(transposed @ np.ascontiguousarray(block[0:3, 3:6]) @ transposed)
    return inverse


@njit
def low_rank_equality_qp(damping, rows, linear, equality, equality_target):
    """Solve ``min ½ xᵀ (damping I + rowsᵀ rows) x - linearᵀ x`` subject to ``equality x = equality_target``.

    The Hessian of the IK's QPs is the damping plus a few task rows (r of them, against n variables): by the
    Woodbury identity ``H⁻¹ = (I - Rᵀ (damping I + R Rᵀ)⁻¹ R) / damping``, so solving takes two Cholesky
    factorisations, of r x r and of the k x k Schur complement of the k equality rows, and products with R and the
    equality, where a dense KKT system of n + k unknowns would cost ~(n + k)³ (measured: 50 unknowns, 16 µs; this,
    a few). Returns ``(solved, x (n,), y (k,))`` with ``H x + equalityᵀ y = linear``; not ``solved`` when the
    equality rows are (nearly) dependent or a number is not finite.
    """
    r, n = rows.shape
    k = equality.shape[0]
    small = rows @ rows.T
    for i in range(r):
        small[i, i] += damping
    solved, factor = _cholesky(small)
    if not solved:
        return False, np.zeros(n), np.zeros(k)
    # H⁻¹ [linear, equalityᵀ] in one pass.
    right = np.empty((n, k + 1))
    right[:, 0] = linear
    right[:, 1:] = equality.T
    projected = rows @ right
    _cholesky_solve(factor, projected)
    inverse = (right - rows.T @ projected) / damping
    to_multipliers = np.ascontiguousarray(inverse[:, 1:])
    schur = equality @ to_multipliers
    solved, schur_factor = _cholesky(0.5 * (schur + schur.T))
    if not solved:
        return False, np.zeros(n), np.zeros(k)
    unconstrained = inverse[:, 0].copy()
    multipliers = (equality @ unconstrained - equality_target).reshape(k, 1)
    _cholesky_solve(schur_factor, multipliers)
    multipliers = multipliers.ravel()
    return True, unconstrained - to_multipliers @ multipliers, multipliers


# A pivot below this share of its diagonal entry makes a matrix singular for _cholesky: the systems it factorises
# are well conditioned unless a leg is straight, and a straight leg is better left to ProxQP.
_PIVOT_SHARE = 1e-12


@njit
def _cholesky(matrix):
    """The lower Cholesky factor of a small symmetric positive definite matrix: ``(True, L)``, or ``(False, _)``
    when a pivot is not positive (or not finite)."""
    n = matrix.shape[0]
    factor = np.zeros((n, n))
    for j in range(n):
        pivot = matrix[j, j]
        for k in range(j):
            pivot -= factor[j, k] * factor[j, k]
        if not pivot > _PIVOT_SHARE * abs(matrix[j, j]) or not np.isfinite(pivot):
            return False, factor
        pivot = np.sqrt(pivot)
        factor[j, j] = pivot
        for i in range(j + 1, n):
            entry = matrix[i, j]
            for k in range(j):
                entry -= factor[i, k] * factor[j, k]
            factor[i, j] = entry / pivot
    return True, factor


@njit
def _cholesky_solve(factor, right):
    """Overwrite ``right`` (n x c) with ``(L Lᵀ)⁻¹ right`` for a factor from :func:`_cholesky`."""
    n, count = right.shape
    for column in range(count):
        for i in range(n):
            entry = right[i, column]
            for j in range(i):
                entry -= factor[i, j] * right[j, column]
            right[i, column] = entry / factor[i, i]
        for i in range(n - 1, -1, -1):
            entry = right[i, column]
            for j in range(i + 1, n):
                entry -= factor[j, i] * right[j, column]
            right[i, column] = entry / factor[i, i]


@njit
def acceleration_solve(
    tasks, soles, columns, task_weights, base_regularisation, joint_regularisation, posture_weight, v, com_terms,
    upper_rotation, com_gains, trunk_rotations, trunk_terms, trunk_stiffness, trunk_damping, posture_difference,
    posture_stiffness, posture_damping, sole_drifts,
):
    """The acceleration QP's targets and solution (see ``WholeBodyIK.accelerations``).

    Args:
        tasks: Lower-CoM, upper-CoM and trunk Jacobians (9 x nv); ``soles`` the two soles' (12 x nv).
        columns: The variables' columns of v: the base (first six) and the free joints (m,).
        task_weights: Per task row (9,); ``base_regularisation`` and ``joint_regularisation`` weigh the squared
            accelerations of the base and of each joint; ``posture_weight`` the posture's pull.
        v: The velocity (nv).
        com_terms: Rows (10 x 3): the whole-body CoM's drift (world frame) and the upper CoM's (in the frame
            ``upper_rotation`` turns into the world's), the lower and upper CoM accelerations asked for, the
            positions and the rates they should have, and their actual positions (the rates come from
            ``tasks @ v``): ``drift_com, drift_upper, acc_lower, acc_upper, ref_lower, ref_upper, rate_lower,
            rate_upper, now_lower, now_upper``.
        com_gains: ``(stiffness, damping, lower_from_com, lower_from_upper)``: the pull onto the references
            (1/s², 1/s) and the masses' ratios that give the lower CoM from the whole and the upper.
        trunk_rotations: The trunk's orientation and its reference (2 x 3 x 3, world frame).
        trunk_terms: Rows (2 x 3): the trunk's angular velocity and drift, trunk frame.
        trunk_stiffness, trunk_damping, posture_stiffness, posture_damping: The PD gains (1/s², 1/s).
        posture_difference: ``q_standing ⊖ q`` of the joints (nv - 6,).
        sole_drifts: The soles' ``J̇ v`` (12,).

    The left sole's constraint gives the base's accelerations from the joints' (:func:`_through_left_sole`), so the
    QP is solved in the joints alone, under the right sole's constraint: its Hessian is then the joint
    regularisation plus 15 rows (the tasks, and the base's regularisation), which :func:`low_rank_equality_qp`
    takes as they are.

    Returns:
        The m accelerations, or NaNs when the constraints are singular.
    """
    stiffness, damping, lower_from_com, lower_from_upper = com_gains[0], com_gains[1], com_gains[2], com_gains[3]
    rates = tasks[0:6] @ v
    upper_drifts = upper_rotation @ com_terms[1]
    targets = np.empty(9)
    trunk_error = rotation_log(trunk_rotations[0].T @ trunk_rotations[1])
    for axis in range(3):
        upper_drift = upper_drifts[axis]
        lower_drift = lower_from_com * com_terms[0, axis] - lower_from_upper * upper_drift
        targets[axis] = (com_terms[2, axis] - lower_drift + stiffness * (com_terms[4, axis] - com_terms[8, axis])
                         + damping * (com_terms[6, axis] - rates[axis]))  # fmt: skip
        targets[3 + axis] = (com_terms[3, axis] - upper_drift + stiffness * (com_terms[5, axis] - com_terms[9, axis])
                             + damping * (com_terms[7, axis] - rates[3 + axis]))  # fmt: skip
        targets[6 + axis] = (trunk_stiffness * trunk_error[axis] - trunk_damping * trunk_terms[0, axis]
                             - trunk_terms[1, axis])  # fmt: skip
    m = columns.size
    n = m - 6
    joints = columns[6:]
    # Rows J a = right-hand side: the tasks (= their targets) and the soles (= minus their drifts), base columns
    # apart; the left sole's then give the base's accelerations from the joints'.
    base_columns = np.empty((21, 6))
    rest = np.empty((21, n + 1))
    for i in range(21):
        source = tasks[i] if i < 9 else soles[i - 9]
        for column in range(6):
            base_columns[i, column] = source[column]
        for column in range(n):
            rest[i, column] = source[joints[column]]
        rest[i, n] = targets[i] if i < 9 else -sole_drifts[i - 9]
    elimination, reduced = _through_left_sole(base_columns, rest, 9)
    to_base, base_offset = np.ascontiguousarray(elimination[:, :n]), elimination[:, n].copy()
    reduced_tasks, task_targets = np.ascontiguousarray(reduced[0:9, :n]), reduced[0:9, n].copy()
    # The cost in the joints: the weighted tasks and the base's regularisation (a_b = base_offset - to_base a_j)
    # as rows, the joint regularisation as the damping.
    sqrt_weights = np.sqrt(task_weights)
    rows = np.empty((15, n))
    rows[:9] = reduced_tasks * sqrt_weights.reshape(-1, 1)
    rows[9:] = np.sqrt(base_regularisation) * to_base
    linear = reduced_tasks.T @ (task_weights * task_targets) + base_regularisation * (to_base.T @ base_offset)
    # The posture pulls the joints only (the base's regularisation targets zero).
    for i in range(n):
        joint = joints[i] - 6
        linear[i] += posture_weight * (posture_stiffness * posture_difference[joint] - posture_damping * v[6 + joint])
    solved, joint_accelerations, _ = low_rank_equality_qp(
        joint_regularisation, rows, linear, np.ascontiguousarray(reduced[15:21, :n]), reduced[15:21, n].copy()
    )
    if not solved:
        return np.full(m, np.nan)
    solution = np.empty(m)
    solution[:6] = base_offset - to_base @ joint_accelerations
    solution[6:] = joint_accelerations
    return solution


@njit
def sub_com_kinematics(
    com_jacobian, upper_jacobian, com, upper_com, left_ankle, right_ankle, lower_from_com, lower_from_upper, tasks,
    lower_com_out, upper_com_out, ankle_point_out,
):
    """The sub-CoMs and their Jacobians from the whole CoM's and the upper body's, and the ankle point.

    The lower body's CoM is ``lower_from_com c - lower_from_upper c_u`` (mass ratios), its Jacobian likewise:
    written into ``tasks[0:3]``, the upper one's into ``tasks[3:6]``; the sub-CoMs (3,, m) and the ankle point, the
    mid-point of the ankle joints, into the three arrays last.
    """
    for axis in range(3):
        for column in range(com_jacobian.shape[1]):
            upper = upper_jacobian[axis, column]
            tasks[axis, column] = lower_from_com * com_jacobian[axis, column] - lower_from_upper * upper
            tasks[3 + axis, column] = upper
        lower_com_out[axis] = lower_from_com * com[axis] - lower_from_upper * upper_com[axis]
        upper_com_out[axis] = upper_com[axis]
        ankle_point_out[axis] = 0.5 * (left_ankle[axis] + right_ankle[axis])


@njit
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
    solved, factor = _cholesky((contact_base * weighting.reshape(1, -1)) @ contact_base.T)
    if not solved:
        return np.full(dynamics.size - 6, np.nan), np.full(12, np.nan)
    total = dynamics[:6].copy().reshape(6, 1)
    _cholesky_solve(factor, total)
    wrenches = weighting * (contact_base.T @ total.ravel())
    return dynamics[6:] - np.ascontiguousarray(sole_joint_columns_t) @ wrenches, wrenches


@njit
def ik_step_result(base, tasks, task_targets, joint_step, task_sqrt_weights):
    """The base's step (6,) for a joint step, and what the step leaves of the task errors, unweighted (9,)."""
    n = joint_step.size
    base_step = base[:, n] - np.ascontiguousarray(base[:, :n]) @ joint_step
    residuals = (task_targets - tasks @ joint_step) / task_sqrt_weights
    return base_step, residuals


# --- the whole-body inverse dynamics (dipmpc.wholebody.dynamics) ----------------------------------------------------


@njit
def contact_map(sole_jacobians, corner_arms, out):
    """The generalised force of unit corner forces (nv x 24): corner ``k``'s three columns are the transposed
    Jacobian of the point ``corner_arms[k]`` (m, world axes, from its sole frame's origin) on that sole,
    ``J_lin - [r]x J_ang`` with the sole's world-aligned Jacobian (``sole_jacobians``, 12 x nv)."""
    nv = sole_jacobians.shape[1]
    for k in range(8):
        sole = k // 4
        rx, ry, rz = corner_arms[k, 0], corner_arms[k, 1], corner_arms[k, 2]
        for column in range(nv):
            lx = sole_jacobians[6 * sole, column]
            ly = sole_jacobians[6 * sole + 1, column]
            lz = sole_jacobians[6 * sole + 2, column]
            wx = sole_jacobians[6 * sole + 3, column]
            wy = sole_jacobians[6 * sole + 4, column]
            wz = sole_jacobians[6 * sole + 5, column]
            # v_point = v + ω x r = v - r x ω
            out[column, 3 * k] = lx - (ry * wz - rz * wy)
            out[column, 3 * k + 1] = ly - (rz * wx - rx * wz)
            out[column, 3 * k + 2] = lz - (rx * wy - ry * wx)


@njit
def dynamics_kinematics(
    joint_jacobians, placements, supports, sole_references, v, com, upper_com, masses, com_velocity,
    upper_velocity_local, upper_drift_local, waist_rotation, ankles, corners, trunk_jacobian, sole_jacobians,
    sole_errors, sole_velocities, lower_com, upper_com_velocity, upper_drift, lower_com_velocity,
    trunk_angular_velocity, ankle_point, corner_arms, corner_positions, contact, trunk_rotation, sole_rotations,
    sole_positions,
):
    """The position- and velocity-level quantities of :meth:`InverseDynamics.update` from one Pinocchio pass.

    ``placements`` holds the trunk's and the two soles' (3 x 4 x 4), ``sole_references`` the soles' references
    (2 x 4 x 4); the subtree's velocity and drift come in the waist joint's frame (``waist_rotation`` turns them).
    Written in place: the frames' world-aligned Jacobians and velocities, the soles' errors to their references
    (world axes: the way to the reference's origin, and the rotation vector onto its orientation), the sub-CoMs and
    their rates, the ankle point, the corners' arms and positions, the contact map (:func:`contact_map`), and the
    trunk's and the soles' rotations and the soles' origins.
    """
    trunk_rotation[:] = placements[0, :3, :3]
    sole_rotations[:] = placements[1:, :3, :3]
    sole_positions[:] = placements[1:, :3, 3]
    frame_jacobian(joint_jacobians, placements[0], supports[0], False, trunk_jacobian)
    frame_jacobian(joint_jacobians, placements[1], supports[1], False, sole_jacobians[0:6])
    frame_jacobian(joint_jacobians, placements[2], supports[2], False, sole_jacobians[6:12])
    total, lower_kg, upper_kg = masses[0], masses[1], masses[2]
    upper_com_velocity[:] = waist_rotation @ upper_velocity_local
    upper_drift[:] = waist_rotation @ upper_drift_local
    for axis in range(3):
        lower_com[axis] = (total * com[axis] - upper_kg * upper_com[axis]) / lower_kg
        lower_com_velocity[axis] = (total * com_velocity[axis] - upper_kg * upper_com_velocity[axis]) / lower_kg
        ankle_point[axis] = 0.5 * (ankles[0, axis] + ankles[1, axis])
    trunk_angular_velocity[:] = np.ascontiguousarray(trunk_jacobian[3:6]) @ v
    sole_velocities[:] = sole_jacobians @ v
    for side in range(2):
        placement = placements[1 + side]
        rotation = np.ascontiguousarray(placement[:3, :3])
        reference = sole_references[side]
        turn = rotation @ rotation_log(np.ascontiguousarray(rotation.T @ np.ascontiguousarray(reference[:3, :3])))
        for axis in range(3):
            sole_errors[6 * side + axis] = reference[axis, 3] - placement[axis, 3]
            sole_errors[6 * side + 3 + axis] = turn[axis]
        for corner in range(4):
            k = 4 * side + corner
            for axis in range(3):
                arm = (rotation[axis, 0] * corners[corner, 0] + rotation[axis, 1] * corners[corner, 1]
                       + rotation[axis, 2] * corners[corner, 2])  # fmt: skip
                corner_arms[k, axis] = arm
                corner_positions[k, axis] = arm + placement[axis, 3]
    contact_map(sole_jacobians, corner_arms, contact)


@njit
def _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, out, constant, corner_floor_n):
    """A block of rows on ``[v̇ (nv); f (24)]`` on the QP's ``y = [v̇_j; β]``: the base's columns through the left
    sole (``v̇_b = base_constant - base_from_joints v̇_j``), each corner's force through the pyramid's generators
    above its floor (``f_k = generators β_k + corner_floor_n e_z``). Written into ``out``; ``constant`` gains the
    base's and the floors' parts."""
    count, nv = on_v.shape
    na = nv - 6
    per_corner = generators.shape[1]
    for i in range(count):
        value = constant[i]
        for b in range(6):
            value += on_v[i, b] * base_constant[b]
        for k in range(8):
            value += on_f[i, 3 * k + 2] * corner_floor_n
        constant[i] = value
        for j in range(na):
            entry = on_v[i, 6 + j]
            for b in range(6):
                entry -= on_v[i, b] * base_from_joints[b, j]
            out[i, j] = entry
        for k in range(8):
            fx, fy, fz = on_f[i, 3 * k], on_f[i, 3 * k + 1], on_f[i, 3 * k + 2]
            for g in range(per_corner):
                out[i, na + per_corner * k + g] = fx * generators[0, g] + fy * generators[1, g] + fz * generators[2, g]


@njit
def dynamics_problem(
    mass_matrix, bias, contact, sole_jacobians, sole_errors, sole_velocities, sole_drifts, sole_gains, generators,
    upper_jacobian, upper_drift, masses, gravity, trunk_jacobian, trunk_drift, trunk_rotation, trunk_angular_velocity,
    trunk_reference, trunk_rate, trunk_gains, external_force, external_arm, corner_arms_from_com, com_target,
    relative_target, com_weights, relative_weight, trunk_weights, momentum_target, momentum_weights, q_joints,
    v_joints, posture_q, posture_v, posture_gains, posture_weights, generator_reference, generator_weight,
    corner_floor_n, torque_limits, lower_limits, upper_limits, velocity_limits, limit_horizon_s, max_acceleration,
):
    """The whole-body inverse dynamics' QP in the joints' accelerations and the corner forces' generator weights,
    scaled to a unit damping (see ``InverseDynamics``).

    The variables are ``y = [v̇_j (na); β (8 x g)]``: each corner force is
    ``f_k = generators β_k + corner_floor_n e_z`` with ``β_k >= 0`` (the friction pyramid's edges, above the
    corner's share of the sole's least load, carried straight down with no friction: should the ground not bear it,
    as under a sole a push unloads, the foot misses no sideways force the QP counted on), and the floating base's
    accelerations follow from the joints' through the left sole's rows, ``v̇_b = base_constant - base_from_joints v̇_j``.
    With ``D`` the posture's and the generators' weights (diagonal) and ``R`` the tasks' weighted rows, the cost is
    ``½ yᵀ (D + Rᵀ R) y + ...``; scaled by ``u = √D y`` its Hessian is ``I + (R D^-½)ᵀ (R D^-½)``, the form
    :func:`active_set_qp` solves.

    The task targets come as PD laws here: the soles' accelerations (``sole_gains``: their errors and velocities), the
    trunk's angular acceleration towards ``trunk_reference`` with the rate ``trunk_rate``, the joints' towards
    ``posture_q``, ``posture_v``. The external force acts at ``external_arm`` from the trunk frame's origin; its
    moment about the CoM is taken out of ``momentum_target``. The joints' acceleration bounds stop each at its position
    limit and bring it within its velocity limit over ``limit_horizon_s``.

    Returns ``(tasks, gradient, equality, equality_target, low, high, rows, row_low, row_high, scale,
    base_from_joints, base_constant, external)`` in ``u``: the task rows, the gradient, the right sole's and the
    floating base's equality rows, the bounds (joint accelerations, generators >= 0), the inequality rows (joint
    torques), ``scale = √D`` (``y = u / scale``), the base's elimination, and the external
    force's generalised force (nv,).
    """
    nv = mass_matrix.shape[0]
    na = nv - 6
    per_corner = generators.shape[1]
    ng = 8 * per_corner
    n = na + ng
    total, lower_kg, upper_kg = masses[0], masses[1], masses[2]
    # The soles' acceleration targets, and the base through the left sole: J_Lb v̇_b + J_Lj v̇_j = a_L.
    sole_targets = sole_gains[0] * sole_errors - sole_gains[1] * sole_velocities - sole_drifts
    inverse = _base_block_inverse(np.ascontiguousarray(sole_jacobians[0:6, 0:6]))
    base_from_joints = inverse @ np.ascontiguousarray(sole_jacobians[0:6, 6:])
    base_constant = inverse @ sole_targets[0:6]
    # The external force's generalised force, through the trunk link's Jacobian at its point of action.
    external = np.zeros(nv)
    ax, ay, az = external_arm[0], external_arm[1], external_arm[2]
    fx, fy, fz = external_force[0], external_force[1], external_force[2]
    # Point velocity v + ω x r: its Jacobian's transpose times F is J_linᵀ F + J_angᵀ (r x F).
    mx, my, mz = ay * fz - az * fy, az * fx - ax * fz, ax * fy - ay * fx
    for column in range(nv):
        external[column] = (trunk_jacobian[0, column] * fx + trunk_jacobian[1, column] * fy
                            + trunk_jacobian[2, column] * fz + trunk_jacobian[3, column] * mx
                            + trunk_jacobian[4, column] * my + trunk_jacobian[5, column] * mz)  # fmt: skip

    # Task rows, weighted: R y + r0, r0 = √w (c - target). The whole CoM, m c̈ = Σ f + m g + F, and the upper CoM
    # relative to the lower one, c̈_u - c̈_l = (m / m_l) (J_u v̇ + J̇_u v) - (Σ f + m g + F) / m_l.
    with_com = com_weights.max() > 0.0
    task_count = (3 if with_com else 0) + (3 if relative_weight > 0.0 else 0) + 6
    tasks = np.zeros((task_count, n))
    residual = np.zeros(task_count)
    row = 0
    if with_com:
        on_v = np.zeros((3, nv))
        on_f = np.zeros((3, 24))
        constant = np.zeros(3)
        for i in range(3):
            for k in range(8):
                on_f[i, 3 * k + i] = 1.0 / total
            constant[i] = gravity[i] + external_force[i] / total - com_target[i]
        out = np.zeros((3, n))
        _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, out, constant, corner_floor_n)
        for i in range(3):
            root = np.sqrt(com_weights[i])
            tasks[row + i] = root * out[i]
            residual[row + i] = root * constant[i]
        row += 3
    if relative_weight > 0.0:
        root = np.sqrt(relative_weight)
        on_v = np.zeros((3, nv))
        on_f = np.zeros((3, 24))
        constant = np.zeros(3)
        for i in range(3):
            for column in range(nv):
                on_v[i, column] = total / lower_kg * upper_jacobian[i, column]
            for k in range(8):
                on_f[i, 3 * k + i] = -1.0 / lower_kg
            constant[i] = (total * upper_drift[i] - total * gravity[i] - external_force[i]) / lower_kg - relative_target[i]
        out = np.zeros((3, n))
        _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, out, constant, corner_floor_n)
        tasks[row : row + 3] = root * out
        residual[row : row + 3] = root * constant
        row += 3
    # The trunk's angular acceleration (world axes) and the centroidal angular momentum's rate, the moment of the
    # contact forces about the CoM: Σ (p_k - c) x f_k (the external force's is out of the target).
    rotation_error = trunk_rotation @ rotation_log(np.ascontiguousarray(trunk_rotation.T @ trunk_reference))
    on_v = np.zeros((6, nv))
    on_f = np.zeros((6, 24))
    constant = np.zeros(6)
    for i in range(3):
        for column in range(nv):
            on_v[i, column] = trunk_jacobian[3 + i, column]
        target = trunk_gains[0] * rotation_error[i] + trunk_gains[1] * (trunk_rate[i] - trunk_angular_velocity[i])
        constant[i] = trunk_drift[i] - target
    for k in range(8):
        rx, ry, rz = corner_arms_from_com[k, 0], corner_arms_from_com[k, 1], corner_arms_from_com[k, 2]
        column = 3 * k
        on_f[3, column + 1], on_f[3, column + 2] = -rz, ry
        on_f[4, column], on_f[4, column + 2] = rz, -rx
        on_f[5, column], on_f[5, column + 1] = -ry, rx
    for i in range(3):
        constant[3 + i] = -momentum_target[i]
    out = np.zeros((6, n))
    _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, out, constant, corner_floor_n)
    for i in range(3):
        tasks[row + i] = np.sqrt(trunk_weights[i]) * out[i]
        residual[row + i] = np.sqrt(trunk_weights[i]) * constant[i]
        tasks[row + 3 + i] = np.sqrt(momentum_weights[i]) * out[3 + i]
        residual[row + 3 + i] = np.sqrt(momentum_weights[i]) * constant[3 + i]
    # The diagonal: the posture's pull on the joints' accelerations, the generators' towards an even share.
    diagonal = np.empty(n)
    gradient = tasks.T @ residual
    for j in range(na):
        target = posture_gains[0] * (posture_q[j] - q_joints[j]) + posture_gains[1] * (posture_v[j] - v_joints[j])
        diagonal[j] = posture_weights[j]
        gradient[j] -= posture_weights[j] * target
    for i in range(ng):
        diagonal[na + i] = generator_weight
        gradient[na + i] -= generator_weight * generator_reference[i]
    scale = np.sqrt(diagonal)
    # Equality: the right sole's rows, then the floating base's six rows of M v̇ + h = G f + external.
    on_v = np.zeros((12, nv))
    on_f = np.zeros((12, 24))
    constant = np.zeros(12)
    for i in range(6):
        for column in range(nv):
            on_v[i, column] = sole_jacobians[6 + i, column]
            on_v[6 + i, column] = mass_matrix[i, column]
        for c in range(24):
            on_f[6 + i, c] = -contact[i, c]
        constant[i] = -sole_targets[6 + i]
        constant[6 + i] = bias[i] - external[i]
    equality = np.zeros((12, n))
    _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, equality, constant, corner_floor_n)
    equality_target = -constant
    # Inequality rows: the joint torques (M v̇ + h - G f - external, actuated rows). Each sole's least load needs
    # none: the corners' floors carry it.
    on_v = np.zeros((na, nv))
    on_f = np.zeros((na, 24))
    offset = np.zeros(na)
    for j in range(na):
        for column in range(nv):
            on_v[j, column] = mass_matrix[6 + j, column]
        for c in range(24):
            on_f[j, c] = -contact[6 + j, c]
        offset[j] = bias[6 + j] - external[6 + j]
    rows = np.zeros((na, n))
    _reduced_rows(on_v, on_f, base_from_joints, base_constant, generators, rows, offset, corner_floor_n)
    row_low = np.empty(na)
    row_high = np.empty(na)
    for j in range(na):
        row_low[j] = -torque_limits[j] - offset[j]
        row_high[j] = torque_limits[j] - offset[j]
    # The bounds: each joint stops at its position limit, and comes back within its velocity limit, over the horizon;
    # each generator weight is >= 0.
    low = np.empty(n)
    high = np.empty(n)
    horizon = limit_horizon_s
    for j in range(na):
        room_low = min(lower_limits[j] - q_joints[j], 0.0)
        room_high = max(upper_limits[j] - q_joints[j], 0.0)
        high_j = min(2.0 * (room_high - v_joints[j] * horizon) / horizon**2, (velocity_limits[j] - v_joints[j]) / horizon)
        low_j = max(2.0 * (room_low - v_joints[j] * horizon) / horizon**2, (-velocity_limits[j] - v_joints[j]) / horizon)
        high_j = min(max(high_j, -max_acceleration), max_acceleration)
        low_j = min(min(max(low_j, -max_acceleration), max_acceleration), high_j)
        low[j], high[j] = low_j, high_j
    for i in range(ng):
        low[na + i], high[na + i] = 0.0, 1e20
    # The scaling u = √D y.
    for i in range(n):
        inverse_scale = 1.0 / scale[i]
        gradient[i] *= inverse_scale
        for r in range(task_count):
            tasks[r, i] *= inverse_scale
        for r in range(12):
            equality[r, i] *= inverse_scale
        for r in range(na):
            rows[r, i] *= inverse_scale
        if low[i] > -1e19:
            low[i] *= scale[i]
        if high[i] < 1e19:
            high[i] *= scale[i]
    return (tasks, gradient, equality, equality_target, low, high, rows, row_low, row_high, scale, base_from_joints,
            base_constant, external)


@njit
def dynamics_solution(u, scale, base_from_joints, base_constant, generators, nv, corner_floor_n):
    """The generalised accelerations (nv,) and the corner forces (24,) of a scaled solution ``u``, each corner's with
    its floor ``corner_floor_n`` (N, vertical)."""
    na = nv - 6
    per_corner = generators.shape[1]
    y = u / scale
    accelerations = np.empty(nv)
    accelerations[6:] = y[:na]
    accelerations[:6] = base_constant - base_from_joints @ y[:na]
    forces = np.zeros(24)
    for k in range(8):
        forces[3 * k + 2] = corner_floor_n
        for g in range(per_corner):
            weight = y[na + per_corner * k + g]
            for axis in range(3):
                forces[3 * k + axis] += generators[axis, g] * weight
    return accelerations, forces


@njit
def dynamics_outputs(mass_matrix, bias, external, contact, solution, corner_arms, corner_positions, com):
    """What a solution ``[v̇; f]`` commands: the joint torques (nv - 6,), the actuated rows of
    ``M v̇ + h - G f - external``; each sole's wrench at its frame's origin (2 x 6, world axes); and the rate of the
    centroidal momentum the contact forces give (6,: their sum, and their moment about the CoM ``com``)."""
    nv = mass_matrix.shape[0]
    torques = np.empty(nv - 6)
    for j in range(nv - 6):
        value = bias[6 + j] - external[6 + j]
        for column in range(nv):
            value += mass_matrix[6 + j, column] * solution[column]
        for c in range(24):
            value -= contact[6 + j, c] * solution[nv + c]
        torques[j] = value
    wrenches = np.zeros((2, 6))
    rate = np.zeros(6)
    for k in range(8):
        sole = k // 4
        fx, fy, fz = solution[nv + 3 * k], solution[nv + 3 * k + 1], solution[nv + 3 * k + 2]
        ax, ay, az = corner_arms[k, 0], corner_arms[k, 1], corner_arms[k, 2]
        px, py, pz = corner_positions[k, 0] - com[0], corner_positions[k, 1] - com[1], corner_positions[k, 2] - com[2]
        wrenches[sole, 0] += fx
        wrenches[sole, 1] += fy
        wrenches[sole, 2] += fz
        wrenches[sole, 3] += ay * fz - az * fy
        wrenches[sole, 4] += az * fx - ax * fz
        wrenches[sole, 5] += ax * fy - ay * fx
        rate[0] += fx
        rate[1] += fy
        rate[2] += fz
        rate[3] += py * fz - pz * fy
        rate[4] += pz * fx - px * fz
        rate[5] += px * fy - py * fx
    return torques, wrenches, rate


@njit
def dynamics_tick(
    mass_matrix, bias, contact, sole_jacobians, sole_errors, sole_velocities, sole_drifts, sole_gains, generators,
    upper_jacobian, upper_drift, masses, gravity, trunk_jacobian, trunk_drift, trunk_rotation, trunk_angular_velocity,
    trunk_reference, trunk_rate, trunk_gains, external_force, external_arm, corner_positions, com, com_target,
    relative_target, com_weights, relative_weight, trunk_weights, momentum_target, momentum_weights, q_joints,
    v_joints, posture_q, posture_v, posture_gains, posture_weights, generator_reference, generator_weight,
    corner_floor_n, torque_limits, lower_limits, upper_limits, velocity_limits, limit_horizon_s, max_acceleration,
    corner_arms, held, at_high, active, active_high, tolerance, attempts,
):
    """One tick of the whole-body inverse dynamics in one call, when the active set search finds its QP's optimum:
    :func:`dynamics_problem` (its arguments, with the corner positions and the CoM instead of their differences),
    :func:`active_set_qp` from the previous tick's active set, and :func:`dynamics_answer`.

    Returns ``(found, torques, accelerations, forces, wrenches, rate, held, at_high, active, active_high)``; when
    ``found`` is false nothing else means anything: the caller builds the problem again for ProxQP (a rare tick) and
    keeps its previous active set. The problem's own arrays never leave the compiled code: each array handed back
    to Python costs about a microsecond, and the problem has thirteen.
    """
    (tasks, gradient, equality, equality_target, low, high, rows, row_low, row_high, scale, base_from_joints,
     base_constant, external) = dynamics_problem(
        mass_matrix, bias, contact, sole_jacobians, sole_errors, sole_velocities, sole_drifts, sole_gains, generators,
        upper_jacobian, upper_drift, masses, gravity, trunk_jacobian, trunk_drift, trunk_rotation,
        trunk_angular_velocity, trunk_reference, trunk_rate, trunk_gains, external_force, external_arm,
        corner_positions - com, com_target, relative_target, com_weights, relative_weight, trunk_weights,
        momentum_target, momentum_weights, q_joints, v_joints, posture_q, posture_v, posture_gains, posture_weights,
        generator_reference, generator_weight, corner_floor_n, torque_limits, lower_limits, upper_limits,
        velocity_limits, limit_horizon_s, max_acceleration,
    )  # fmt: skip
    found, u, held, at_high, active, active_high = active_set_qp(
        tasks, 1.0, gradient, equality, equality_target, low, high, rows, row_low, row_high, held, at_high, active,
        active_high, tolerance, attempts,
    )  # fmt: skip
    if not found:
        nv = mass_matrix.shape[0]
        return (False, np.zeros(nv - 6), np.zeros(nv), np.zeros(24), np.zeros((2, 6)), np.zeros(6), held, at_high,
                active, active_high)  # fmt: skip
    torques, accelerations, forces, wrenches, rate = dynamics_answer(
        u, scale, base_from_joints, base_constant, generators, corner_floor_n, mass_matrix, bias, external, contact,
        corner_arms, corner_positions, com,
    )  # fmt: skip
    return True, torques, accelerations, forces, wrenches, rate, held, at_high, active, active_high


@njit
def dynamics_answer(u, scale, base_from_joints, base_constant, generators, corner_floor_n, mass_matrix, bias, external,
                    contact, corner_arms, corner_positions, com):  # fmt: skip
    """What a scaled solution ``u`` of the inverse dynamics' QP commands: :func:`dynamics_solution`, then
    :func:`dynamics_outputs`. Returns ``(torques, accelerations, forces, wrenches, rate)``."""
    accelerations, forces = dynamics_solution(u, scale, base_from_joints, base_constant, generators,
                                              mass_matrix.shape[0], corner_floor_n)  # fmt: skip
    torques, wrenches, rate = dynamics_outputs(mass_matrix, bias, external, contact,
                                               np.concatenate((accelerations, forces)), corner_arms, corner_positions,
                                               com)  # fmt: skip
    return torques, accelerations, forces, wrenches, rate
