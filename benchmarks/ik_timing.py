"""Per-tick time of the whole-body IK, ``WholeBodyIK.solve``, beside pink solving the equivalent problem.

Both run the same closed loop at 1 kHz from the standing posture, ``q <- q_ref`` every tick, tracking sub-CoM
references that sway 2 cm (upper) and 1 cm (lower) forward and sideways at 1 Hz. dipmpc: both soles fixed (hard),
lower- and upper-CoM tasks, trunk orientation, posture, joint position and velocity limits; its QP solved by one
KKT system when the previous tick's active bounds still fit, else by ProxQP dense warm-started. pink (``pin-pink``): both soles as hard frame constraints, a CoM task on the total CoM of the same
references, the same trunk-orientation and posture tasks and weights, its default configuration and velocity
limits, warm-started from the previous step; every QP solver installed for qpsolvers among proxqp, daqp and
quadprog is timed, and the fastest is the ``pink`` row. A tick is timed whole: kinematics, QP, integration.

All solvers are warmed up, then timed in interleaved batches so that they share the machine's load; the ratio to
pink is the median of the ratios of batches timed back to back. Targets (``TARGET_US``, ``TARGET_RATIO_TO_PINK``): talos median <= 250 µs, and
<= 0.5x pink's fastest.

    python benchmarks/ik_timing.py [--robots talos g1] [--json FILE]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import qpsolvers

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import time_interleaved  # noqa: E402

import dipmpc  # noqa: E402
from dipmpc.atomic import write_json_atomic  # noqa: E402
from dipmpc.wholebody import IKWeights, WholeBodyIK  # noqa: E402

# A quarter of the 1 ms tick, leaving the rest to the MPC, the torque QP and the simulation.
TARGET_US = {"talos": 250.0}
# Half of pink's fastest: what a solver built for this one problem should gain over a general one.
TARGET_RATIO_TO_PINK = 0.5
DT_S = 1e-3
PINK_SOLVERS = ("proxqp", "daqp", "quadprog")
# pink's Tikhonov damping: its base has no posture task, and quadprog needs a positive-definite Hessian.
PINK_DAMPING = 1e-6


def references(robot: dipmpc.Humanoid):
    """Sub-CoM targets at tick ``k``: the standing sub-CoMs swaying forward and sideways at 1 Hz."""
    lower, upper = robot.sub_coms(robot.q_standing)

    def at(tick: int):
        phase = 2.0 * math.pi * tick * DT_S
        sway = np.array([math.sin(phase), 0.5 * math.sin(2.0 * phase), 0.0])
        return lower + 0.01 * sway, upper + 0.02 * sway

    return at


def dipmpc_tick(robot: dipmpc.Humanoid):
    ik = WholeBodyIK(robot, dt_s=DT_S)
    reference = references(robot)
    state = {"q": robot.q_standing.copy(), "tick": 0}

    def tick():
        lower, upper = reference(state["tick"])
        state["q"] = ik.solve(state["q"], lower, upper).q_ref
        state["tick"] += 1

    return tick


def pink_tick(robot: dipmpc.Humanoid, solver: str):
    import pink  # noqa: PLC0415 - optional (the ``bench`` extra)
    from pink.tasks import ComTask, FrameTask, PostureTask  # noqa: PLC0415

    weights = IKWeights()
    model = pin.Model(robot.model)  # pink caches its limits on the model: keep the robot's clean
    q = robot.q_standing.copy()
    configuration = pink.Configuration(model, model.createData(), q)
    feet = []
    for frame_id in robot.sole_frame_ids:
        task = FrameTask(model.frames[frame_id].name, position_cost=1.0, orientation_cost=1.0)
        task.set_target(configuration.get_transform_frame_to_world(task.frame))
        feet.append(task)
    # pink's costs multiply the error before squaring: cost = sqrt(weight).
    com = ComTask(cost=math.sqrt(weights.lower_com_per_m2))
    trunk_name = model.frames[WholeBodyIK(robot).trunk_frame_id].name
    trunk = FrameTask(trunk_name, position_cost=0.0, orientation_cost=math.sqrt(weights.trunk_per_rad2))
    trunk.set_target(configuration.get_transform_frame_to_world(trunk_name))
    posture = PostureTask(cost=math.sqrt(weights.posture_per_rad2))
    posture.set_target(robot.q_standing)
    tasks = [com, trunk, posture]
    reference = references(robot)
    masses = robot.lower_mass_kg / robot.total_mass_kg, robot.upper_mass_kg / robot.total_mass_kg
    state = {"q": q, "tick": 0, "step": None}

    def tick():
        lower, upper = reference(state["tick"])
        com.set_target(masses[0] * lower + masses[1] * upper)
        configuration.update(state["q"])
        velocity = pink.solve_ik(
            configuration, tasks, DT_S, solver=solver, damping=PINK_DAMPING, constraints=feet,
            initvals=state["step"],
        )  # fmt: skip
        state["step"] = velocity * DT_S
        q = pin.integrate(model, state["q"], state["step"])
        # The QP meets the limits to its tolerance only, and pink refuses to start from 1e-6 beyond them.
        q[7:] = np.clip(q[7:], model.lowerPositionLimit[7:], model.upperPositionLimit[7:])
        state["q"] = q
        state["tick"] += 1

    return tick


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--calls", type=int, default=500, help="ticks per timed batch")
    parser.add_argument("--repeats", type=int, default=7, help="batches per solver, interleaved")
    parser.add_argument("--json", type=Path, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    solvers = [s for s in PINK_SOLVERS if s in qpsolvers.available_solvers]
    rows = []
    for name in args.robots:
        robot = dipmpc.load_robot(name)
        functions = {"dipmpc": dipmpc_tick(robot)} | {solver: pink_tick(robot, solver) for solver in solvers}
        times = time_interleaved(functions, args.calls, args.repeats)
        ours = times.pop("dipmpc")
        pink_times = times
        fastest = min(pink_times, key=lambda s: pink_times[s]["median_us"])
        pink_median = pink_times[fastest]["median_us"]
        # The ratio of batches timed back to back, then the median over repeats: robust to the load changing.
        ratio = float(np.median(np.divide(ours["batches_us"], pink_times[fastest]["batches_us"])))
        rows.append({
            "robot": name, "solver": "dipmpc", "nv": robot.model.nv,
            "median_us": ours["median_us"], "p99_us": ours["p99_us"],
            "batch_spread_us": [ours["min_us"], ours["max_us"]],
            "ratio_to_pink": ratio, "target_us": TARGET_US.get(name),
        })  # fmt: skip
        rows.append({
            "robot": name, "solver": "pink", "nv": robot.model.nv, "qp_solver": fastest,
            "median_us": pink_median, "p99_us": pink_times[fastest]["p99_us"],
            "batch_spread_us": [pink_times[fastest]["min_us"], pink_times[fastest]["max_us"]],
            "all_qp_solvers_median_us": {s: t["median_us"] for s, t in pink_times.items()},
        })  # fmt: skip
    header = ("robot", "solver", "median µs", "p99 µs", "batches µs", "vs pink", "target")
    print("{:<7} {:<16} {:>10} {:>8} {:>14} {:>8} {:>8}".format(*header))
    for row in rows:
        label = row["solver"] if row["solver"] == "dipmpc" else f"pink ({row['qp_solver']})"
        ratio = f"{row['ratio_to_pink']:.2f}x" if "ratio_to_pink" in row else ""
        target = f"<= {row['target_us']:.0f}" if row.get("target_us") else ""
        spread = f"{row['batch_spread_us'][0]:.0f}-{row['batch_spread_us'][1]:.0f}"
        print(
            f"{row['robot']:<7} {label:<16} {row['median_us']:>10.1f} {row['p99_us']:>8.1f} {spread:>14} "
            f"{ratio:>8} {target:>8}"
        )
    for row in rows:
        if row["solver"] == "pink":
            others = ", ".join(f"{s} {t:.0f} µs" for s, t in row["all_qp_solvers_median_us"].items())
            print(f"  pink on {row['robot']}: {others}")
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    ours = [r for r in rows if r["solver"] == "dipmpc"]
    missed = [r["robot"] for r in ours if r["ratio_to_pink"] > TARGET_RATIO_TO_PINK]
    missed += [r["robot"] for r in ours if r["target_us"] is not None and r["median_us"] > r["target_us"]]
    if missed:
        print(f"target missed for {missed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
