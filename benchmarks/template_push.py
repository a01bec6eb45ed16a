"""Push recovery on the nonlinear template: J_max of each MPC strategy beside the model's limits, for a given push.

For each robot (its pendulum parameters and limits), push direction and strategy, this finds by bisection the
largest impulse of a 0.1 s push that the MPC recovers from on the template simulator, and prints it beside

- the analytic ankle bound and ankle + hip bound for the same push (:mod:`dipmpc.bounds`),
- the offline optimum: the largest push a trajectory optimisation over the same nonlinear template, with the
  same constraints and frozen coordinates, recovers from (:mod:`dipmpc.optimum`) — the model's true limit.
  Its trajectory holds the CoP on the support's edge for most of its recovery; ``--optimum-cop-margin`` keeps it that
  far (m) inside, the limit of a controller that keeps such a margin.

``--push-height`` says where the push acts: ``torso`` (the default) where ``dipmpc bench push`` pushes the robot,
the CoM of its heaviest trunk body (above the hip: the template is pushed on rod 2), with the bounds of the robot
as one rigid body pushed there; ``com`` at the CoM's height, with the linear inverted pendulum's bounds (a point
mass pushed at its CoM); or a height above the ground in metres (rigid-body bounds).

``--mpc`` picks the MPC's configuration (:data:`dipmpc.mpc.CONFIGURATIONS`): ``standing`` (the default, the robot
loop's: 0.1 s intervals, later rows linearised about standing, pushes expected to stop at once),
``relinearised`` (0.05 s intervals, the rows relinearised about each tick's first plan and solved again, a detected
push expected to last 0.1 s from its start, 0.01 kept from the reach ranges' ends), ~4x the solve time
(``benchmarks/mpc_timing.py --mpc relinearised``), or ``nonlinear`` (multiple shooting of the exact pendulum by
real-time SQP, :mod:`dipmpc.mpc.nonlinear`), ~2-3x the solve time (``benchmarks/mpc_timing.py --mpc nonlinear``).

``--robot-results`` takes the ``results.json`` of ``dipmpc bench push`` and prints, per robot, direction and
strategy, the bound, the template's optimum and J_max and the robot's J_max side by side (markdown), with the share
of its template the robot keeps. ``--from-json`` reprints a table from an earlier ``--json`` without computing it.

    python benchmarks/template_push.py [--robots talos g1] [--directions ...] [--strategies ...] [--mpc standing]
                                       [--push-height torso|com|METRES] [--optimum-cop-margin METRES] [--json FILE]
                                       [--robot-results docs/push_recovery/results.json] [--from-json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from tqdm import tqdm

import dipmpc
from dipmpc.atomic import write_json_atomic
from dipmpc.bench.template_push import DURATION_S, STRATEGIES, template_cell
from dipmpc.bounds import DIRECTIONS
from dipmpc.mpc import CONFIGURATIONS

TARGET_OF_OPTIMUM = {"ankle": 0.95, "hip": 0.9, "full": 0.9}
TARGET_FULL_OVER_ANKLE = 1.2
# Below this share of its template's J_max, the comparison table marks the robot's.
KEPT_OF_TEMPLATE = 0.85


def push_height(text: str) -> str | float:
    if text in ("torso", "com"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: use torso, com or a height above the ground in metres") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--directions", nargs="+", default=list(DIRECTIONS), choices=list(DIRECTIONS))
    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES), choices=list(STRATEGIES))
    parser.add_argument("--mpc", choices=list(CONFIGURATIONS), default="standing",
                        help="the MPC's configuration (see above)")  # fmt: skip
    parser.add_argument("--push-height", type=push_height, default="torso", metavar="torso|com|METRES",
                        help="where the push acts (see above; default: torso)")  # fmt: skip
    parser.add_argument("--optimum-cop-margin", type=float, default=0.0, metavar="METRES",
                        help="the optimum keeps its CoP this far from the support's edges (default: 0)")  # fmt: skip
    parser.add_argument("--json", type=Path, help="write one row per (robot, direction, strategy) to this file")
    parser.add_argument("--robot-results", type=Path, metavar="RESULTS_JSON",
                        help="a results.json of dipmpc bench push: print the robot beside its template")  # fmt: skip
    parser.add_argument("--from-json", type=Path, metavar="FILE",
                        help="the rows of an earlier --json: print them instead of computing")  # fmt: skip
    args = parser.parse_args(argv)
    if args.from_json:
        rows = json.loads(args.from_json.read_text())
    else:
        rows = compute(args)
        if args.json:
            write_json_atomic(args.json, rows)
            print(f"wrote {args.json}")
    print_table(rows)
    if args.robot_results:
        print()
        print("\n".join(comparison_table(rows, json.loads(args.robot_results.read_text()))))
    return 0


def compute(args) -> list[dict]:
    cells = [(r, d, s) for r in args.robots for d in args.directions for s in args.strategies]
    robots = {name: dipmpc.load_robot(name) for name in args.robots}
    started = time.perf_counter()
    rows = [
        template_cell(robots[robot], direction, strategy, args.push_height, args.mpc, DURATION_S,
                      optimum_cop_margin_m=args.optimum_cop_margin)
        for robot, direction, strategy in tqdm(cells, desc="template pushes", unit="cell", file=sys.stderr)
    ]  # fmt: skip
    print(f"MPC configuration: {args.mpc} {CONFIGURATIONS[args.mpc]}")
    if args.optimum_cop_margin:
        print(f"The optimum keeps its CoP {args.optimum_cop_margin * 1e3:g} mm from the support's edges.")
    print(f"{len(cells)} cells in {time.perf_counter() - started:.0f} s")
    return rows


def _push_description(rows) -> str:
    at = rows[0].get("push_at", "com")
    if at == "com":
        return "at the CoM height"
    heights = {row["robot"]: row["push_height_m"] for row in rows}
    where = ", ".join(f"{robot} {height:.3f} m" for robot, height in heights.items())
    return f"{'at the torso' if at == 'torso' else 'at'} ({where} above the ground)"


def print_table(rows) -> None:
    print(f"\nTemplate push recovery ({rows[0].get('push_duration_s', DURATION_S):g} s push {_push_description(rows)};"
          " impulses in N s)")  # fmt: skip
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
    shares = [row["optimum_cop_at_edge_share"] for row in rows if row.get("optimum_cop_at_edge_share") is not None]
    if shares:
        print(f"\nThe optima hold their CoP within 1 mm of the support's edges for {100 * min(shares):.0f}-"
              f"{100 * max(shares):.0f} % of their recovery.")  # fmt: skip
    failures = [row for row in rows if row.get("first_failure_reason")]
    if failures:
        print("\nFirst failure (the smallest push the MPC did not recover from; s after the push began):")
        for row in failures:
            cell = f"{row['robot']:<6} {row['direction']:<9} {row['strategy']:<6}"
            print(f"  {cell} {row['first_failure_ns']:>6.2f} N s: {row['first_failure_time_s']:.2f} s, "
                  f"{row['first_failure_reason']}")  # fmt: skip
    if rows[0].get("push_at", "com") == "com":
        print(
            "\nThe bounds are the linear inverted pendulum's: one point mass at constant height, pushed at its CoM,"
            "\nthe CoP jumping to the support's edge at once and held there. The template's ankle strategy is a rigid"
            "\npendulum with two masses and their rotational inertias (more inertia about the ankle than a point mass"
            "\nat the CoM), pivoting at the ankle above the sole, its CoP reached through the dynamics; and it must"
            "\ncome to rest within the horizon."
        )
    else:
        print(
            "\nThe bounds are the robot as one rigid body (its composite inertia, pivoting at the ankle above the"
            "\nsole) pushed at the same height, the CoP at the support's edge from the start, and for ankle + hip a"
            "\nflywheel for the upper body (dipmpc.bounds). The template's ankle strategy is that body, its CoP reached"
            "\nthrough the dynamics; and it must come to rest within the horizon."
        )


def comparison_table(rows, robot_results: dict) -> list[str]:
    """Markdown lines: per robot, direction and strategy, the bound (ankle for ``ankle``, ankle + hip otherwise),
    the template's optimum and MPC J_max, the robot's J_max (from ``dipmpc bench push``) and its share of the
    template MPC's (in bold below :data:`KEPT_OF_TEMPLATE`) and of the optimum."""
    robot_j_max = {(r["robot"], r["direction"], r["strategy"]): r["j_max_ns"] for r in robot_results["rows"]}
    lines = [
        "| robot | push | strategy | bound | template optimum | template MPC (of optimum) | robot | robot / template "
        "| robot / optimum |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    notes = []
    for robot, point in robot_results.get("push_points", {}).items():
        heights = [row["push_height_m"] for row in rows if row["robot"] == robot]
        if heights and abs(heights[0] - point["height_m"]) > 1e-3:
            notes.append(f"{robot}: the template is pushed {heights[0]:.3f} m above the ground, the robot "
                         f"{point['height_m']:.3f} m: not the same push.")  # fmt: skip
    for row in rows:
        bound = row["ankle_bound_ns"] if row["strategy"] == "ankle" else row["ankle_hip_bound_ns"]
        template, optimum = row["j_max_ns"], row["optimum_ns"]
        of_optimum = f" ({template / optimum:.2f})" if optimum > 0 else ""
        robot = robot_j_max.get((row["robot"], row["direction"], row["strategy"]))
        if robot is None:
            robot_text = kept_text = of_optimum_text = "–"
        else:
            kept = robot / template if template > 0 else math.nan
            robot_text, kept_text = f"{robot:g}", f"{kept:.2f}"
            of_optimum_text = f"{robot / optimum:.2f}" if optimum > 0 else "–"
            if kept < KEPT_OF_TEMPLATE:
                kept_text = f"**{kept_text}**"
        lines.append(f"| {row['robot']} | {row['direction']} | {row['strategy']} | {bound:.1f} | {optimum:.1f} "
                     f"| {template:.2f}{of_optimum} | {robot_text} | {kept_text} | {of_optimum_text} |")  # fmt: skip
    return lines + ([""] + notes if notes else [])


def _mark(value: float, target: float) -> str:
    return "ok" if value >= target else "MISS"


if __name__ == "__main__":
    sys.exit(main())
