"""Compiled kernels of the nonlinear MPC (:mod:`dipmpc.mpc.nonlinear`): its rows along a plan, with their exact slopes.

One call per sequential-quadratic-programming iteration evaluates every constraint row of the horizon, at both ends of
every interval, on the exact pendulum, and writes their slopes in the planned accelerations into the QP's matrix.

A row is affine in a point's *dynamics* ``d = (M q̈ + b - Q_push, m1 p̈1 + m2 p̈2 - (F, 0))`` (the generalised forces
the inputs must supply, and the mass-acceleration part of the ground reaction): the centre of pressure, the vertical
reaction, friction, the four inputs. ``d`` is :func:`dipmpc.pendulum.forces_and_reaction` minus the push, and its
slopes in ``q`` and ``q̇`` are its derivatives in the same complex-number form (plane vectors ``z + i x``, rod i's
direction ``e^{iθi}``), carried forward by hand: each coordinate moves the two masses' accelerations and the rods'
directions, and through them the generalised forces. Its slope in ``q̈`` is exact by linearity.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def point_dynamics(m1, m2, l1, gravity, inertia1, inertia2, q, dq, ddq, push_height_m, force_n, with_slopes, out,
                   slopes):
    """The dynamics ``d`` (6,) of one point into ``out`` and, with ``with_slopes``, their slopes (6 x 12: in q, q̇,
    q̈) into ``slopes``, for a horizontal push ``force_n`` (N) at ``push_height_m`` above the pivot (on the rods'
    material point there, as :meth:`~dipmpc.pendulum.ReconfigurablePendulum.push_forces`)."""
    theta1, theta2, d1, d2 = q[0], q[1], q[2], q[3]
    w1, w2, v1, v2 = dq[0], dq[1], dq[2], dq[3]
    alpha1, alpha2, b1, b2 = ddq[0], ddq[1], ddq[2], ddq[3]
    e1, e2 = np.exp(1j * theta1), np.exp(1j * theta2)
    c1, c2 = np.conj(e1), np.conj(e2)
    turning1, turning2 = 1j * alpha1 - w1 * w1, 1j * alpha2 - w2 * w2
    along1 = b1 + d1 * turning1 + 2j * v1 * w1
    along2 = b2 + d2 * turning2 + 2j * v2 * w2
    mass1 = along1 * e1
    relative2 = along2 * e2
    mass2 = l1 * turning1 * e1 + relative2
    force1 = m1 * (mass1 + gravity)
    force2 = m2 * (mass2 + gravity)
    in_rod1, in_rod1_of_2, in_rod2 = force1 * c1, force2 * c1, force2 * c2
    reaction = m1 * mass1 + m2 * mass2
    top = l1 * np.cos(theta1)
    above = push_height_m > top
    out[0] = d1 * in_rod1.imag + l1 * in_rod1_of_2.imag + inertia1 * alpha1
    out[1] = d2 * in_rod2.imag + inertia2 * alpha2
    out[2] = in_rod1.real
    out[3] = in_rod2.real
    out[4] = reaction.imag - force_n
    out[5] = reaction.real
    if above:
        out[0] -= top * force_n
        out[1] -= (push_height_m - top) * force_n
    else:
        out[0] -= push_height_m * force_n
    if not with_slopes:
        return
    # Per direction of (q, q̇): how the masses' accelerations, the conjugate directions and d1, d2 themselves move.
    for column in range(8):
        moved1 = 0j
        moved2 = 0j
        turn1 = 0j
        turn2 = 0j
        own1 = 0.0
        own2 = 0.0
        if column == 0:
            moved1 = 1j * mass1
            moved2 = 1j * l1 * turning1 * e1
            turn1 = -1j * c1
        elif column == 1:
            moved2 = 1j * relative2
            turn2 = -1j * c2
        elif column == 2:
            moved1 = turning1 * e1
            own1 = 1.0
        elif column == 3:
            moved2 = turning2 * e2
            own2 = 1.0
        elif column == 4:
            moved1 = (-2.0 * d1 * w1 + 2j * v1) * e1
            moved2 = -2.0 * l1 * w1 * e1
        elif column == 5:
            moved2 = (-2.0 * d2 * w2 + 2j * v2) * e2
        elif column == 6:
            moved1 = 2j * w1 * e1
        else:
            moved2 = 2j * w2 * e2
        rod1 = m1 * moved1 * c1 + force1 * turn1
        rod1_of_2 = m2 * moved2 * c1 + force2 * turn1
        rod2 = m2 * moved2 * c2 + force2 * turn2
        moved_reaction = m1 * moved1 + m2 * moved2
        slopes[0, column] = own1 * in_rod1.imag + d1 * rod1.imag + l1 * rod1_of_2.imag
        slopes[1, column] = own2 * in_rod2.imag + d2 * rod2.imag
        slopes[2, column] = rod1.real
        slopes[3, column] = rod2.real
        slopes[4, column] = moved_reaction.imag
        slopes[5, column] = moved_reaction.real
    if above and force_n != 0.0:
        lever = l1 * np.sin(theta1) * force_n
        slopes[0, 0] += lever
        slopes[1, 0] -= lever
    # In q̈: the forces of unit accelerations at this posture with no gravity, at rest.
    for column in range(4):
        n1 = 1j if column == 0 else 0j
        n2 = 1j if column == 1 else 0j
        r1 = (1.0 if column == 2 else 0.0) + d1 * n1
        r2 = (1.0 if column == 3 else 0.0) + d2 * n2
        unit1 = r1 * e1
        unit2 = l1 * n1 * e1 + r2 * e2
        rod1 = m1 * unit1 * c1
        rod1_of_2, rod2 = m2 * unit2 * c1, m2 * unit2 * c2
        unit_reaction = m1 * unit1 + m2 * unit2
        slopes[0, 8 + column] = d1 * rod1.imag + l1 * rod1_of_2.imag + (inertia1 if column == 0 else 0.0)
        slopes[1, 8 + column] = d2 * rod2.imag + (inertia2 if column == 1 else 0.0)
        slopes[2, 8 + column] = rod1.real
        slopes[3, 8 + column] = rod2.real
        slopes[4, 8 + column] = unit_reaction.imag
        slopes[5, 8 + column] = unit_reaction.real


@njit(cache=True)
def horizon_rows(
    m1, m2, l1, gravity, inertia1, inertia2, times, selection, nominal_q, x0, accelerations, q_now, dq_now, servo,
    push_height_m, point_forces, point_tightening_m, row_matrix, row_constant, reach_matrix, reach_constant,
    reach_brake, capture_low_m, capture_high_m, stop_acceleration, stop_matrix, stop_constant, with_slopes, values,
    slopes,
):
    """Every row of the nonlinear MPC's horizon at the plan ``accelerations`` (N n,) from the free state ``x0`` (2 n,),
    as ``values >= 0`` (see :class:`dipmpc.mpc.nonlinear.NonlinearProblem` for their order), and with
    ``with_slopes`` each row's slopes (rows x 3 n) in its node's free coordinates, rates and its interval's
    accelerations (:func:`assemble_rows` turns them into slopes in the plan).

    The nodes' states follow the accelerations exactly (a double integrator over the intervals ``times``). Per
    interval ``k`` the point rows (``row_matrix @ d + row_constant``, d the dynamics of :func:`point_dynamics`) are
    evaluated at its start and at its end, with its accelerations: the start of the first one at the actual state
    ``(q_now, dq_now)`` with ``servo`` added to the accelerations (its state is given: no slopes there);
    ``point_forces`` (2 N,) is the push (N) expected at each, at ``push_height_m``, and ``point_tightening_m`` (2 N,)
    how much further inside the CoP rows (the first two) keep. Then the reach rows, linear in the coordinates, halfway
    through the interval and at node ``k+1``, where a mass moving towards its row's bound at a rate ``k̇`` also needs
    ``reach_brake k̇²`` of room to stop. Last, the final node's capture point inside ``[capture_low_m, capture_high_m]`` (m, relative to the
    pivot: the CoM plus its velocity over ω = sqrt(g / z_CoM)). Then the first interval's CoP rows should the push
    stop now (``stop_matrix @ d + stop_constant``, d at the actual state with no push, the accelerations moved by
    ``stop_acceleration``: what the same inputs give without the push's generalised forces).
    """
    n = selection.shape[1]
    steps = times.size - 1
    rows = row_matrix.shape[0]
    reach_rows = reach_matrix.shape[0]
    weight = (m1 + m2) * gravity
    z = np.empty((steps + 1, n))
    v = np.empty((steps + 1, n))
    z[0] = x0[:n]
    v[0] = x0[n:]
    for k in range(steps):
        dt = times[k + 1] - times[k]
        for i in range(n):
            acceleration = accelerations[k * n + i]
            z[k + 1, i] = z[k, i] + dt * v[k, i] + 0.5 * dt * dt * acceleration
            v[k + 1, i] = v[k, i] + dt * acceleration
    dynamics = np.empty(6)
    point_slopes = np.empty((6, 12))
    q = np.empty(4)
    dq = np.empty(4)
    ddq = np.empty(4)
    row = 0
    for k in range(steps):
        for end in range(2):
            node = k + end
            for i in range(4):
                q[i] = q_now[i] if node == 0 else nominal_q[i]
                dq[i] = dq_now[i] if node == 0 else 0.0
                ddq[i] = servo[i] if node == 0 else 0.0
                for j in range(n):
                    if node > 0:
                        q[i] += selection[i, j] * z[node, j]
                        dq[i] += selection[i, j] * v[node, j]
                    ddq[i] += selection[i, j] * accelerations[k * n + j]
            point_dynamics(m1, m2, l1, gravity, inertia1, inertia2, q, dq, ddq, push_height_m,
                           point_forces[2 * k + end], with_slopes, dynamics, point_slopes)  # fmt: skip
            # The CoP rows keep a further ``tightening`` inside: ``tightening R_z / (m g)`` off their values.
            tightening = point_tightening_m[2 * k + end]
            for r in range(rows):
                value = row_constant[r]
                for c in range(6):
                    value += row_matrix[r, c] * dynamics[c]
                if r < 2:
                    value -= tightening * (1.0 + dynamics[5] / weight)
                values[row + r] = value
                if with_slopes:
                    for c in range(3 * n):
                        slopes[row + r, c] = 0.0
                    for part in range(3):
                        if part < 2 and node == 0:
                            continue
                        for i in range(4):
                            on_dynamics = 0.0
                            for c in range(6):
                                on_dynamics += row_matrix[r, c] * point_slopes[c, 4 * part + i]
                            if r < 2:
                                on_dynamics -= tightening * point_slopes[5, 4 * part + i] / weight
                            for j in range(n):
                                slopes[row + r, part * n + j] += on_dynamics * selection[i, j]
            row += rows
        # The reach rows halfway through the interval (from node k: z + v dt/2 + a dt²/8), where a coordinate
        # that turns back inside the interval peaks, then at its end.
        dt = times[k + 1] - times[k]
        for r in range(reach_rows):
            value = reach_constant[r]
            for j in range(n):
                value += reach_matrix[r, j] * (z[k, j] + 0.5 * dt * v[k, j] + 0.125 * dt * dt * accelerations[k * n + j])
            values[row + r] = value
            if with_slopes:
                for j in range(n):
                    slopes[row + r, j] = reach_matrix[r, j]
                    slopes[row + r, n + j] = 0.5 * dt * reach_matrix[r, j]
                    slopes[row + r, 2 * n + j] = 0.125 * dt * dt * reach_matrix[r, j]
        row += reach_rows
        for r in range(reach_rows):
            value = reach_constant[r]
            towards = 0.0
            for j in range(n):
                value += reach_matrix[r, j] * z[k + 1, j]
                towards -= reach_matrix[r, j] * v[k + 1, j]
            towards = max(towards, 0.0)
            values[row + r] = value - reach_brake[r] * towards * towards
            if with_slopes:
                for j in range(n):
                    slopes[row + r, j] = reach_matrix[r, j]
                    slopes[row + r, n + j] = 2.0 * reach_brake[r] * towards * reach_matrix[r, j]
                    slopes[row + r, 2 * n + j] = 0.0
        row += reach_rows
    # The final capture point.
    for i in range(4):
        q[i] = nominal_q[i]
        dq[i] = 0.0
        for j in range(n):
            q[i] += selection[i, j] * z[steps, j]
            dq[i] += selection[i, j] * v[steps, j]
    theta1, theta2, d1, d2 = q[0], q[1], q[2], q[3]
    w1, w2, v1, v2 = dq[0], dq[1], dq[2], dq[3]
    mass = m1 + m2
    s1, c1, s2, c2 = np.sin(theta1), np.cos(theta1), np.sin(theta2), np.cos(theta2)
    lever1 = m1 * d1 + m2 * l1
    com_x = (lever1 * s1 + m2 * d2 * s2) / mass
    com_z = (lever1 * c1 + m2 * d2 * c2) / mass
    com_x_slope = np.array([lever1 * c1, m2 * d2 * c2, m1 * s1, m2 * s2]) / mass
    com_z_slope = np.array([-lever1 * s1, -m2 * d2 * s2, m1 * c1, m2 * c2]) / mass
    rate_x = com_x_slope @ dq
    rate_x_slope = np.array([-lever1 * s1 * w1 + m1 * c1 * v1, -m2 * d2 * s2 * w2 + m2 * c2 * v2, m1 * c1 * w1,
                             m2 * c2 * w2]) / mass  # fmt: skip
    height = max(com_z, 1e-3)
    time_constant = np.sqrt(height / gravity)
    capture = com_x + rate_x * time_constant
    values[row] = capture_high_m - capture
    values[row + 1] = capture - capture_low_m
    if with_slopes:
        on_q = com_x_slope + rate_x_slope * time_constant + rate_x * com_z_slope / (2.0 * np.sqrt(gravity * height))
        on_rate = time_constant * com_x_slope
        for j in range(n):
            q_part, rate_part = 0.0, 0.0
            for i in range(4):
                q_part += on_q[i] * selection[i, j]
                rate_part += on_rate[i] * selection[i, j]
            slopes[row, j], slopes[row, n + j], slopes[row, 2 * n + j] = -q_part, -rate_part, 0.0
            slopes[row + 1, j], slopes[row + 1, n + j], slopes[row + 1, 2 * n + j] = q_part, rate_part, 0.0
    row += 2
    for i in range(4):
        ddq[i] = servo[i] + stop_acceleration[i]
        for j in range(n):
            ddq[i] += selection[i, j] * accelerations[j]
    point_dynamics(m1, m2, l1, gravity, inertia1, inertia2, q_now, dq_now, ddq, push_height_m, 0.0, with_slopes, dynamics,
                   point_slopes)  # fmt: skip
    for r in range(stop_matrix.shape[0]):
        value = stop_constant[r]
        for c in range(6):
            value += stop_matrix[r, c] * dynamics[c]
        values[row + r] = value
        if with_slopes:
            for c in range(3 * n):
                slopes[row + r, c] = 0.0
            for i in range(4):
                on_dynamics = 0.0
                for c in range(6):
                    on_dynamics += stop_matrix[r, c] * point_slopes[c, 8 + i]
                for j in range(n):
                    slopes[row + r, 2 * n + j] += on_dynamics * selection[i, j]


@njit(cache=True)
def assemble_rows(times, n, row_node, row_interval, slopes, chosen, accelerations, values, slack_of_row, constraints,
                  lower):
    """Write the rows ``chosen`` (m,) (-1: an empty slot) into the QP: their slopes in the plan's accelerations
    (from :func:`horizon_rows`' per-row ``slopes``: an interval ``j`` before a row's node moves the node's coordinates
    by ``dt_j (t_node - t_j - dt_j / 2)`` and its rates by ``dt_j`` per unit of acceleration; the row's own interval
    ``row_interval`` through its accelerations), a one in the row's slack column, and ``lower`` such that
    ``constraints @ [a; s] >= lower`` is the row linearised about ``accelerations``."""
    n_accelerations = accelerations.size
    for slot in range(chosen.size):
        constraints[slot, :] = 0.0
        row = chosen[slot]
        if row < 0:
            lower[slot] = -1e20
            continue
        node = row_node[row]
        for j in range(node):
            dt = times[j + 1] - times[j]
            on_coordinates = dt * (times[node] - times[j] - 0.5 * dt)
            for i in range(n):
                constraints[slot, j * n + i] = on_coordinates * slopes[row, i] + dt * slopes[row, n + i]
        interval = row_interval[row]
        if interval >= 0:
            for i in range(n):
                constraints[slot, interval * n + i] += slopes[row, 2 * n + i]
        constraints[slot, n_accelerations + slack_of_row[row]] = 1.0
        planned = 0.0
        for c in range(n_accelerations):
            planned += constraints[slot, c] * accelerations[c]
        lower[slot] = planned - values[row]


@njit(cache=True)
def choose_rows(times, n, row_node, row_interval, values, slopes, screen, always, chosen, multipliers, wanted,
                distance):
    """Fill the QP's row slots ``chosen`` (m,; -1 empty) with the rows that may bind: the rows ``always`` (those of
    what is applied now), those that bound the previous solution (a nonzero multiplier in their slot), then the
    others nearest to binding while slots remain and their distance is below ``screen``. A row's distance is its
    value over the sum of its slopes' magnitudes in the plan's accelerations (as :func:`assemble_rows` writes them):
    how large a change of every acceleration would take it to zero, whatever the row's unit. A row already in a slot
    keeps it (so that its multiplier warm-starts the next solve); ``multipliers`` of the slots that change are
    zeroed. ``wanted`` and ``distance`` are work arrays of the rows' size."""
    slots = chosen.size
    wanted[:] = False
    count = 0
    for row in always[:slots]:
        wanted[row] = True
        count += 1
    for slot in range(slots):
        if count < slots and chosen[slot] >= 0 and multipliers[slot] != 0.0 and not wanted[chosen[slot]]:
            wanted[chosen[slot]] = True
            count += 1
    for row in range(values.size):
        node = row_node[row]
        size = 0.0
        for j in range(node):
            dt = times[j + 1] - times[j]
            on_coordinates = dt * (times[node] - times[j] - 0.5 * dt)
            for i in range(n):
                size += abs(on_coordinates * slopes[row, i] + dt * slopes[row, n + i])
        if row_interval[row] >= 0:
            for i in range(n):
                size += abs(slopes[row, 2 * n + i])
        distance[row] = values[row] / max(size, 1e-12)
    near = np.flatnonzero(distance < screen)
    order = near[np.argsort(distance[near])]
    for row in order:
        if count >= slots:
            break
        if not wanted[row]:
            wanted[row] = True
            count += 1
    for slot in range(slots):
        row = chosen[slot]
        if row >= 0 and wanted[row]:
            wanted[row] = False
        else:
            chosen[slot] = -1
    slot = 0
    for row in range(values.size):
        if wanted[row]:
            while chosen[slot] >= 0:
                slot += 1
            chosen[slot] = row
            multipliers[slot] = 0.0
    for slot in range(slots):
        if chosen[slot] < 0:
            multipliers[slot] = 0.0


@njit(cache=True)
def penalty(values, slack_of_row, priority, weight, quadratic):
    """The exact penalty of rows ``values >= 0`` that give way through slacks: per slack, the largest violation of its
    rows ``s``, costing ``priority (weight s + quadratic s² / 2)``."""
    needed = np.zeros(priority.size)
    for row in range(values.size):
        slack = slack_of_row[row]
        if -values[row] > needed[slack]:
            needed[slack] = -values[row]
    total = 0.0
    for slack in range(priority.size):
        total += priority[slack] * (weight * needed[slack] + 0.5 * quadratic * needed[slack] ** 2)
    return total


@njit(cache=True)
def family_violations(values, family_of_row, out):
    """The largest violation (>= 0) of the rows ``values >= 0`` of each family into ``out``."""
    out[:] = 0.0
    for row in range(values.size):
        family = family_of_row[row]
        if -values[row] > out[family]:
            out[family] = -values[row]
