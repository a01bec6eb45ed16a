"""Push recovery on the template: what a robot's own pendulum model recovers from, for the push a robot is given.

For a robot, a push direction and a strategy, :func:`template_cell` finds by bisection the largest impulse of a
rectangular push that the MPC recovers from on the nonlinear template pendulum (:mod:`dipmpc.template`), and gives
it beside the offline optimum of the same model and push (:mod:`dipmpc.optimum`) and the analytic bounds
(:mod:`dipmpc.bounds`). The push acts at a given height: by default where the robot benchmark pushes the robot, on
the trunk (above the hip: on rod 2). ``benchmarks/template_push.py`` tabulates it; ``dipmpc bench push`` sets it
beside the robot's own J_max.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..bounds import ankle_bound_ns, ankle_hip_bound_ns, direction_plane, push_geometry
from ..limits import planar_limits
from ..mpc import CONFIGURATIONS, PlanarMPC
from ..optimum import largest_recoverable_push
from ..template import Push, TemplateRun, TemplateSimulator, push_point_height_m
from .search import ImpulseSearch

STRATEGIES = ("ankle", "hip", "full")
DURATION_S = 0.1
OBSERVE_S = 4.0
RESOLUTION_NS = 0.25
# The MPC re-plans every 5 ms on the template.
CONTROL_PERIOD_S = 0.005


def template_trial(
    params, limits, nominal_q, strategy: str, impulse_ns: float, sign: float, height_m: float,
    configuration: str = "standing", duration_s: float = DURATION_S,
) -> TemplateRun:  # fmt: skip
    """One push of ``impulse_ns`` (N s) over ``duration_s`` along ``sign`` at ``height_m`` above the ankle point, on
    the template under the MPC (``strategy``, ``configuration`` of :data:`dipmpc.mpc.CONFIGURATIONS`): the run,
    whose ``survived`` says whether it recovered and ``reason`` and ``fall_time_s`` (s after the push began) how it
    failed."""
    mpc = PlanarMPC(params, limits, nominal_q, strategy, control_period_s=CONTROL_PERIOD_S,
                    **CONFIGURATIONS[configuration])  # fmt: skip
    simulator = TemplateSimulator(mpc.pendulum, limits)
    push = Push(sign * impulse_ns / duration_s, duration_s, 0.0, height_m)
    return simulator.run(lambda t, q, dq: mpc.control(q, dq), nominal_q, push, duration_s=duration_s + OBSERVE_S,
                         control_period_s=CONTROL_PERIOD_S)  # fmt: skip


def search_impulses(
    trial: Callable[[float], TemplateRun], guesses_ns: Sequence[float], resolution_ns: float = RESOLUTION_NS
) -> tuple[ImpulseSearch, dict[float, TemplateRun]]:
    """J_max by the push benchmark's bisection (:class:`~dipmpc.bench.search.ImpulseSearch`), bracketed from
    ``guesses_ns``, with ``trial(impulse)`` giving each impulse's run: the finished search (every impulse tried below
    its ``j_max_ns`` survived) and the runs that failed, by impulse."""
    search = ImpulseSearch(guesses_ns, resolution_ns)
    failed = {}
    while (impulse := search.next_impulse_ns()) is not None:
        run = trial(impulse)
        search.record(impulse, run.survived)
        if not run.survived:
            failed[impulse] = run
    return search, failed


def _share_at_edge(optimum, limits, within_m: float = 1e-3) -> float | None:
    """The share of the optimum's intervals whose CoP lies within ``within_m`` of the support's edges (None when
    IPOPT failed)."""
    if not optimum.success:
        return None
    low, high = limits.cop_range_m
    cop = np.asarray(optimum.cop_m)
    return float(np.mean((cop - low < within_m) | (high - cop < within_m)))


def template_cell(
    robot, direction: str | float, strategy: str, push_at: str | float = "torso",
    configuration: str = "standing", duration_s: float = DURATION_S, resolution_ns: float = RESOLUTION_NS,
    optimum_cop_margin_m: float = 0.0,
) -> dict:  # fmt: skip
    """The template's J_max, its optimum and the analytic bounds for one robot, push direction and strategy.

    Args:
        robot: The :class:`~dipmpc.humanoid.Humanoid` whose pendulum and limits the template takes.
        direction: As :func:`dipmpc.bounds.direction_plane` takes it.
        strategy: One of :data:`STRATEGIES`.
        push_at: Where the push acts (:func:`dipmpc.template.push_point_height_m`): ``"torso"``, where the robot
            benchmark pushes; ``"com"``, at the CoM's height, with the bounds of a point mass pushed there (the
            linear inverted pendulum's); or a height above the ground (m).
        configuration: The MPC's configuration (:data:`dipmpc.mpc.CONFIGURATIONS`).
        duration_s, resolution_ns: The push's duration (s) and the bisection's resolution (N s).
        optimum_cop_margin_m: The optimum keeps its CoP this far (m) from the support's edges: the best that any
            controller of the model can do while it keeps that margin (the MPC's own run is not changed).

    Returns:
        A row of JSON values: ``j_max_ns``, ``optimum_ns`` (0 when IPOPT fails; ``optimum_status`` says why),
        ``optimum_cop_at_edge_share`` (the share of its recovery the optimum holds its CoP within 1 mm of an edge),
        ``ankle_bound_ns``, ``ankle_hip_bound_ns`` (N s), ``push_height_m`` (above the ground), the inputs, and
        how the smallest push that failed did: ``first_failure_ns`` (N s; ``None`` when none failed),
        ``first_failure_reason`` and ``first_failure_time_s`` (s after the push began).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown template strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
    plane, sign = direction_plane(direction)
    params, limits = robot.pendulum_parameters[plane], planar_limits(robot, plane)
    nominal = robot.pendulum_state(robot.q_standing).plane(plane).q
    ground_height_m = push_point_height_m(robot, push_at)
    height_m = ground_height_m - params.ankle_height_m
    geometry = push_geometry(robot, direction) if push_at == "com" else push_geometry(robot, direction, ground_height_m)
    optimum_limits = limits.with_cop_margin(optimum_cop_margin_m, "optimum_cop_margin_m")
    optimum = largest_recoverable_push(params, optimum_limits, nominal, strategy, height_m, sign, duration_s)
    search, failed = search_impulses(
        lambda impulse: template_trial(params, limits, nominal, strategy, impulse, sign, height_m, configuration,
                                       duration_s),  # fmt: skip
        [ankle_bound_ns(geometry, duration_s), max(resolution_ns, optimum.impulse_ns)],
        resolution_ns,
    )
    first_failure = search.first_failure_ns
    failure = failed.get(first_failure)
    return {
        "robot": robot.name,
        "direction": direction,
        "strategy": strategy,
        "j_max_ns": search.j_max_ns,
        "first_failure_ns": first_failure,
        "first_failure_reason": None if failure is None else failure.reason,
        "first_failure_time_s": None if failure is None else failure.fall_time_s,
        "ankle_bound_ns": ankle_bound_ns(geometry, duration_s),
        "ankle_hip_bound_ns": ankle_hip_bound_ns(geometry, duration_s),
        "optimum_ns": optimum.impulse_ns,
        "optimum_status": optimum.status,
        "optimum_cop_margin_m": optimum_cop_margin_m,
        "optimum_cop_at_edge_share": _share_at_edge(optimum, optimum_limits),
        "push_at": push_at,
        "push_height_m": ground_height_m,
        "mpc": configuration,
    }
