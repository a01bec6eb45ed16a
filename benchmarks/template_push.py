"""Push recovery on the nonlinear template pendulum: J_max of each MPC strategy beside the model's limits.

For each robot (its pendulum parameters and limits), push direction and strategy, this finds by bisection the
largest impulse of a 0.1 s push that the MPC recovers from on the template simulator, and prints it beside

- the analytic ankle bound and ankle + hip bound (DESIGN §6, :mod:`dipmpc.bounds`),
- the offline optimum: the largest push a trajectory optimisation over the same nonlinear template, with the
  same constraints and frozen coordinates, recovers from (:mod:`dipmpc.optimum`) — the model's true limit.

The template is pushed at the height of its CoM, as the analytic bounds assume.

``--mpc`` picks the MPC's configuration (:data:`dipmpc.mpc.CONFIGURATIONS`): ``standing`` (the default, the robot
loop's: 0.1 s intervals, later rows linearised about standing, pushes expected to stop at once) or
``relinearised`` (0.05 s intervals, the rows relinearised about each tick's first plan and solved again, a detected
push expected to last 0.1 s from its start, 0.01 kept from the reach ranges' ends), ~4x the solve time
(``benchmarks/mpc_timing.py --mpc relinearised``).

    python benchmarks/template_push.py [--robots talos g1] [--directions ...] [--strategies ...] [--mpc standing]
                                       [--json FILE]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from tqdm import tqdm

import dipmpc
from dipmpc.atomic import write_json_atomic
from dipmpc.bench.search import ImpulseSearch
from dipmpc.bounds import DIRECTIONS, ankle_bound_ns, ankle_hip_bound_ns, direction_plane, push_geometry
from dipmpc.limits import planar_limits
from dipmpc.mpc import CONFIGURATIONS, PlanarMPC
from dipmpc.optimum import largest_recoverable_push
from dipmpc.pendulum import ReconfigurablePendulum
from dipmpc.template import Push, TemplateSimulator

DURATION_S = 0.1
OBSERVE_S = 4.0
RESOLUTION_NS = 0.25
CONTROL_PERIOD_S = 0.005
TARGET_OF_OPTIMUM = {"ankle": 0.95, "hip": 0.9, "full": 0.9}
TARGET_FULL_OVER_ANKLE = 1.2


def recovers(params, limits, nominal, strategy, impulse_ns, sign, height_m, configuration="standing") -> bool:
    mpc = PlanarMPC(params, limits, nominal, strategy, control_period_s=CONTROL_PERIOD_S,
                    **CONFIGURATIONS[configuration])  # fmt: skip
    simulator = TemplateSimulator(mpc.pendulum, limits)
    push = Push(sign * impulse_ns / DURATION_S, DURATION_S, 0.0, height_m)
    run = simulator.run(lambda t, q, dq: mpc.control(q, dq), nominal, push, duration_s=DURATION_S + OBSERVE_S,
                        control_period_s=CONTROL_PERIOD_S)
    return run.survived


def largest_recovered(predicate, guesses_ns) -> float:
    """J_max by the benchmark's bisection (:class:`dipmpc.bench.search.ImpulseSearch`), bracketed from ``guesses_ns``."""
    search = ImpulseSearch(guesses_ns, RESOLUTION_NS)
    while (impulse := search.next_impulse_ns()) is not None:
        search.record(impulse, predicate(impulse))
    return search.j_max_ns


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--directions", nargs="+", default=list(DIRECTIONS), choices=list(DIRECTIONS))
    parser.add_argument("--strategies", nargs="+", default=["ankle", "hip", "full"], choices=["ankle", "hip", "full"])
    parser.add_argument("--mpc", choices=list(CONFIGURATIONS), default="standing",
                        help="the MPC's configuration (see above)")
    parser.add_argument("--json", type=Path, help="write one row per (robot, direction, strategy) to this file")
    args = parser.parse_args(argv)
    rows = []
    cells = [(r, d, s) for r in args.robots for d in args.directions for s in args.strategies]
    robots = {name: dipmpc.load_robot(name) for name in args.robots}
    started = time.perf_counter()
    for robot_name, direction, strategy in tqdm(cells, desc="template pushes", unit="cell", file=sys.stderr):
        robot = robots[robot_name]
        plane, sign = direction_plane(direction)
        params, limits = robot.pendulum_parameters[plane], planar_limits(robot, plane)
        nominal = robot.pendulum_state(robot.q_standing).plane(plane).q
        height = ReconfigurablePendulum(params).com(nominal)[1]
        geometry = push_geometry(robot, direction)
        optimum = largest_recoverable_push(params, limits, nominal, strategy, height, sign, DURATION_S)
        j_max = largest_recovered(
            lambda j: recovers(params, limits, nominal, strategy, j, sign, height, args.mpc),
            [ankle_bound_ns(geometry, DURATION_S), max(RESOLUTION_NS, optimum.impulse_ns)],
        )
        rows.append({
            "robot": robot_name,
            "direction": direction,
            "strategy": strategy,
            "j_max_ns": j_max,
            "ankle_bound_ns": ankle_bound_ns(geometry, DURATION_S),
            "ankle_hip_bound_ns": ankle_hip_bound_ns(geometry, DURATION_S),
            "optimum_ns": optimum.impulse_ns,
            "optimum_status": optimum.status,
            "push_height_m": height + params.ankle_height_m,
            "mpc": args.mpc,
        })  # fmt: skip
    print(f"MPC configuration: {args.mpc} {CONFIGURATIONS[args.mpc]}")
    print_table(rows)
    print(f"\n{len(cells)} cells in {time.perf_counter() - started:.0f} s")
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    return 0


def print_table(rows) -> None:
    print("\nTemplate push recovery (0.1 s push at the CoM height; impulses in N s)")
    print(f"{'robot':<6} {'direction':<9} {'strategy':<6} {'J_max':>6} {'optimum':>8} {'of opt':>7} {'target':>9}"
          f" {'ankle bd':>9} {'ank+hip bd':>10} {'full/ankle':>10} {'opt f/a':>7} {'1.2x needs':>10}")  # fmt: skip
    by_cell = {(r["robot"], r["direction"], r["strategy"]): r for r in rows}
    for row in rows:
        ratio = row["j_max_ns"] / row["optimum_ns"] if row["optimum_ns"] > 0 else math.nan
        target = TARGET_OF_OPTIMUM[row["strategy"]]
        line = (
            f"{row['robot']:<6} {row['direction']:<9} {row['strategy']:<6} {row['j_max_ns']:>6.2f} "
            f"{row['optimum_ns']:>8.2f} {ratio:>7.2f} {_mark(ratio, target):>4} {target:>4.2f} {row['ankle_bound_ns']:>8.2f} "
            f"{row['ankle_hip_bound_ns']:>10.2f}"
        )
        ankle = by_cell.get((row["robot"], row["direction"], "ankle"))
        if row["strategy"] == "full" and ankle and ankle["j_max_ns"] > 0 and row["optimum_ns"] > 0:
            full_over_ankle = row["j_max_ns"] / ankle["j_max_ns"]
            # What the model itself allows, and what the 1.2 x ankle target asks of full against its own optimum.
            optimum_ratio = row["optimum_ns"] / ankle["optimum_ns"] if ankle["optimum_ns"] > 0 else math.nan
            needs = TARGET_FULL_OVER_ANKLE * ankle["j_max_ns"] / row["optimum_ns"]
            line += (f" {full_over_ankle:>5.2f} {_mark(full_over_ankle, TARGET_FULL_OVER_ANKLE):>4}"
                     f" {optimum_ratio:>7.2f} {needs:>10.2f}")  # fmt: skip
        print(line)
    print(
        "\nfull/ankle is the two MPC strategies' J_max ratio (target >= 1.2); opt f/a is the same ratio of the two"
        "\noptima, the model's own; 1.2x needs is the share of its optimum full must reach for 1.2 x the ankle"
        "\nstrategy's J_max. Where opt f/a is near 1.2, no controller of the model meets that target short of the"
        "\noptimum itself."
    )
    print(
        "\nWhere the ankle optimum and the analytic ankle bound differ: the bound is the linear inverted pendulum —"
        "\none point mass at constant height, the CoP jumping to the toe at once and held there for ever. The"
        "\ntemplate's ankle strategy is a rigid pendulum with two masses and their rotational inertias (more inertia"
        "\nabout the ankle than a point mass at the CoM), pivoting at the ankle above the sole, its CoP limited by"
        "\nthe same support edge but reached through the dynamics; and it must come to rest within the horizon."
    )


def _mark(value: float, target: float) -> str:
    return "ok" if value >= target else "MISS"


if __name__ == "__main__":
    sys.exit(main())
