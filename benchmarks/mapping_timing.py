"""Time of the body-to-pendulum map, ``Humanoid.pendulum_state(q, v)``, per robot.

Beside it, in batches taking turns with the map's, Pinocchio's ``jacobianCenterOfMass`` alone (the floor of the
map's cost): the ratio is the median of the ratios of batches timed one after the other, comparable across
machines and across the load phases of one. Target (``TARGET_RATIO``): the map's median within 5 times
``jacobianCenterOfMass``'s, for every robot.

    python benchmarks/mapping_timing.py [--robots talos g1 icub] [--json FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import time_interleaved  # noqa: E402

import dipmpc  # noqa: E402
from dipmpc.atomic import write_json_atomic  # noqa: E402

# The map needs the CoM and its Jacobian, one subtree's and the ankles', and a few joint placements: a few
# jacobianCenterOfMass calls' worth of work.
TARGET_RATIO = 5.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1", "icub"])
    parser.add_argument("--calls", type=int, default=500, help="calls per batch (default 500)")
    parser.add_argument("--repeats", type=int, default=21, help="batches of each, taking turns (default 21)")
    parser.add_argument("--json", type=Path, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    rows = []
    rng = np.random.default_rng(0)
    for name in args.robots:
        robot = dipmpc.load_robot(name)
        q = robot.q_standing
        v = rng.normal(0.0, 0.3, robot.model.nv)
        data = robot.model.createData()
        times = time_interleaved({
            "map": lambda: robot.pendulum_state(q, v),
            "floor": lambda: pin.jacobianCenterOfMass(robot.model, data, q, True),
        }, calls=args.calls, repeats=args.repeats)  # fmt: skip
        mapping, floor = times["map"], times["floor"]
        ratios = np.array(mapping["batches_us"]) / np.array(floor["batches_us"])
        rows.append({
            "robot": name,
            "nv": robot.model.nv,
            "median_us": mapping["median_us"],
            "p99_us": mapping["p99_us"],
            "batch_spread_us": [mapping["min_us"], mapping["max_us"]],
            "jacobian_com_median_us": floor["median_us"],
            "ratio_to_jacobian_com": float(np.median(ratios)),
            "ratio_spread": [float(ratios.min()), float(ratios.max())],
            "target_ratio": TARGET_RATIO,
        })  # fmt: skip
    print(f"{'robot':<7} {'nv':>3} {'median µs':>10} {'p99 µs':>8} {'batches µs':>14} {'jacobianCoM µs':>15} "
          f"{'ratio':>6} {'ratios':>9} {'target':>7}")
    for row in rows:
        target = f"<= {row['target_ratio']:g}"
        spread = f"{row['batch_spread_us'][0]:.1f}-{row['batch_spread_us'][1]:.1f}"
        ratios = f"{row['ratio_spread'][0]:.1f}-{row['ratio_spread'][1]:.1f}"
        print(
            f"{row['robot']:<7} {row['nv']:>3} {row['median_us']:>10.1f} {row['p99_us']:>8.1f} {spread:>14} "
            f"{row['jacobian_com_median_us']:>15.2f} {row['ratio_to_jacobian_com']:>6.1f} {ratios:>9} {target:>7}"
        )
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    missed = [r["robot"] for r in rows if r["ratio_to_jacobian_com"] > r["target_ratio"]]
    if missed:
        print(f"target missed for {missed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
