"""Per-tick time of the robot-loop balance controller, ``BalanceController.step``, in MuJoCo, for talos and g1, in
torque and position actuation.

Each run stands the robot 1 s in its standing posture, pushes its torso forward for 0.1 s with half its analytic
ankle bound (a moderate push) and goes on 1.9 s, under the ``full`` controller at a 1 kHz tick with the MPC every
10th tick. In torque mode a tick is the whole-body inverse-dynamics QP (the simulation applies its torques and a
light joint damping); in position mode it is the IK, the acceleration QP and the inverse dynamics (the simulation
applies the joint impedance). Measured per tick with ``time.perf_counter``: ``BalanceController.step`` and
``Simulation.step``. Reported: the median and p99 of the ticks in which the MPC ran (its plan changed), of the other
ticks, the mean tick over the run, the mean simulation step, and the real-time factor of controller plus simulation.
Numbers are medians over ``--runs`` runs, with the range over runs; the two actuations take turns, run by run, and
the torque / position ratio of mean ticks is the median of the runs' ratios. Before them, one run per robot and
actuation is not counted (``--warmup``): a process's first run also loads the compiled kernels from their cache and
builds the QP solvers' workspaces.

Absolute times differ several-fold between machines: every run also times Pinocchio's ``computeAllTerms`` for the
robot at its standing posture (the machine's yardstick), and the tables quote ticks beside it.

BLAS runs single-threaded, as in a real-time loop (on a loaded two-core machine OpenBLAS's worker threads stall
calls by a scheduler slice, ~4 ms); set ``OPENBLAS_NUM_THREADS`` to measure otherwise.

Targets, talos: MPC-tick median <= 1 ms, mean tick <= 300 µs, controller + simulation >= 3x real time; the torque /
position ratio of mean ticks <= 1.0 for every robot. The deadline over all ticks, planning ones included, for every
robot: p99 <= 1.5x the median tick, mean tick <= 12x the yardstick; the table also gives the max and the shares of
ticks over 1 ms and 2 ms.

Planning inline and in the background take turns as well (``--planning both``, the default): in the background the
tick that takes a plan is the "MPC tick". ``--paced`` starts each tick a period after the last, as a robot loop does;
unpaced, the loop runs as fast as it can, and a background plan's few ticks of latency are less wall time than in a
robot loop, so the taking tick may wait for it.

    python benchmarks/tick_timing.py [--robots talos g1] [--actuation both] [--planning both] [--paced] [--runs 3]
                                     [--json FILE] [--stages]

``--stages`` adds one instrumented run per robot and actuation that times each stage of a tick.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# Before NumPy loads OpenBLAS (see the module docstring).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

import dipmpc  # noqa: E402
from dipmpc.atomic import write_json_atomic  # noqa: E402
from dipmpc.bounds import ankle_bound_ns, push_geometry  # noqa: E402
from dipmpc.controller import ACTUATIONS, BalanceController  # noqa: E402
from dipmpc.planning import PLANNING  # noqa: E402
from dipmpc.sim import Simulation  # noqa: E402

TICK_S = 1e-3
MPC_EVERY = 10
STAND_S, PUSH_S, AFTER_S = 1.0, 0.1, 1.9
PUSH_FRACTION_OF_ANKLE_BOUND = 0.5
# A planning tick within the 1 ms period, a mean tick that leaves most of it to the rest of a robot's loop, and
# room to simulate three seconds per wall second (measured on a fast machine: slower ones miss them in proportion).
TARGETS = {"talos": {"median_us": 1000.0, "mean_tick_us": 300.0, "real_time_factor": 3.0}}
# The torque QP takes over the position mode's IK, acceleration QP and inverse dynamics: it must not cost more.
TORQUE_OVER_POSITION_TARGET = 1.0
# A robot loop's deadline: the worst ticks matter. Over all ticks, planning ones included: p99 within this multiple
# of the median, and a mean tick within this multiple of the yardstick (every robot).
DEADLINE_TARGETS = {"p99_over_median": 1.5, "mean_over_yardstick": 12.0}
DEADLINES_US = (1000.0, 2000.0)


def yardstick_us(robot: dipmpc.Humanoid, calls: int = 2000) -> float:
    """Pinocchio's ``computeAllTerms`` for the robot at its standing posture (µs a call, best of 3 batches)."""
    model = robot.model
    data = model.createData()
    q, v = robot.q_standing, np.zeros(model.nv)
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(calls):
            pin.computeAllTerms(model, data, q, v)
        best = min(best, (time.perf_counter() - start) / calls)
    return best * 1e6


def controller_for(robot: dipmpc.Humanoid, actuation: str, planning: str = "inline") -> BalanceController:
    return BalanceController(robot, "full", tick_s=TICK_S, mpc_every=MPC_EVERY, actuation=actuation,
                             planning=planning)  # fmt: skip


def push_force_n(robot: dipmpc.Humanoid) -> float:
    return PUSH_FRACTION_OF_ANKLE_BOUND * ankle_bound_ns(push_geometry(robot, "forward"), PUSH_S) / PUSH_S


def run_once(robot: dipmpc.Humanoid, simulation: Simulation, actuation: str, planning: str = "inline",
             paced: bool = False) -> dict:  # fmt: skip
    """One stand-push-recover run; per-tick times in seconds and whether the robot stood it. ``paced``: each tick
    starts a tick period after the one before, as in a robot loop (else as soon as the last simulation step ends)."""
    with controller_for(robot, actuation, planning) as controller:
        return _run(controller, simulation, paced)


def _run(controller: BalanceController, simulation: Simulation, paced: bool) -> dict:
    robot = controller.robot
    simulation.reset()
    simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    force_n = push_force_n(robot)
    ticks = round((STAND_S + PUSH_S + AFTER_S) / TICK_S)
    push_tick = round(STAND_S / TICK_S)
    step_s, sim_s = np.empty(ticks), np.empty(ticks)
    planned = np.zeros(ticks, dtype=bool)
    plan = None
    loop_start = time.perf_counter()
    for tick in range(ticks):
        if paced:
            _wait_until(loop_start + tick * TICK_S)
        if tick == push_tick:
            simulation.push(np.array([force_n, 0.0, 0.0]), PUSH_S)
        start = time.perf_counter()
        command = controller.step(simulation.q, simulation.v)
        middle = time.perf_counter()
        simulation.step(command.tau_ff, command.q_ref, command.v_ref)
        end = time.perf_counter()
        step_s[tick], sim_s[tick] = middle - start, end - middle
        planned[tick] = command.plan is not plan
        plan = command.plan
    wall_s = time.perf_counter() - loop_start
    return {
        "step_s": step_s, "sim_s": sim_s, "planned": planned, "wall_s": wall_s, "simulated_s": ticks * TICK_S,
        "fell": simulation.fallen, "stepped": simulation.stepped, "impulse_ns": force_n * PUSH_S,
    }  # fmt: skip


def _wait_until(deadline: float) -> None:
    """Sleep to within ~0.2 ms of ``deadline`` (``time.perf_counter`` s), then spin: a sleep alone wakes up to a
    scheduler slice late."""
    left_s = deadline - time.perf_counter()
    if left_s > 3e-4:
        time.sleep(left_s - 2e-4)
    while time.perf_counter() < deadline:
        pass


def summarise(run: dict) -> dict:
    mpc_us, other_us = run["step_s"][run["planned"]] * 1e6, run["step_s"][~run["planned"]] * 1e6
    all_us = run["step_s"] * 1e6
    return {
        "all_median_us": float(np.median(all_us)),
        "all_p99_us": float(np.percentile(all_us, 99)),
        "all_max_us": float(np.max(all_us)),
        **{f"share_over_{deadline:.0f}_us": float(np.mean(all_us > deadline)) for deadline in DEADLINES_US},
        "median_us": float(np.median(mpc_us)),
        "p99_us": float(np.percentile(mpc_us, 99)),
        "other_median_us": float(np.median(other_us)),
        "other_p99_us": float(np.percentile(other_us, 99)),
        "mean_tick_us": float(np.mean(run["step_s"]) * 1e6),
        "mean_sim_step_us": float(np.mean(run["sim_s"]) * 1e6),
        "real_time_factor": run["simulated_s"] / run["wall_s"],
        "mpc_ticks": int(run["planned"].sum()),
        "yardstick_us": run["yardstick_us"],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--actuation", choices=(*ACTUATIONS, "both"), default="both",
                        help="torque, position, or both taking turns (default: both, with their ratio)")  # fmt: skip
    parser.add_argument("--runs", type=int, default=3, help="runs per robot and actuation (interleaved)")
    parser.add_argument("--warmup", type=int, default=1, help="uncounted runs per robot and actuation first")
    parser.add_argument("--json", type=Path, help="write one row per robot and actuation to this JSON file")
    parser.add_argument("--planning", choices=(*PLANNING, "both"), default="both",
                        help="where the MPC runs: within the tick (inline), in a worker process (background), or "
                             "both taking turns (default)")  # fmt: skip
    parser.add_argument("--paced", action="store_true",
                        help="start each tick a tick period after the last, as a robot loop does (default: as soon "
                             "as the simulation step ends, for the real-time factor)")  # fmt: skip
    parser.add_argument("--stages", action="store_true",
                        help="after the timed runs, one instrumented run per robot and actuation timing each stage")
    args = parser.parse_args(argv)
    actuations = ACTUATIONS if args.actuation == "both" else (args.actuation,)
    plannings = PLANNING if args.planning == "both" else (args.planning,)
    robots = {name: dipmpc.load_robot(name) for name in args.robots}
    simulations = {name: Simulation(robot, TICK_S) for name, robot in robots.items()}
    keys = [(name, actuation, planning) for name in robots for actuation in actuations for planning in plannings]
    runs = {key: [] for key in keys}
    warmup = {key: [] for key in keys}
    for _ in range(args.warmup):
        for key in keys:
            name, actuation, planning = key
            run = run_once(robots[name], simulations[name], actuation, planning, args.paced)
            warmup[key].append(_real_time_factor(run))
    for (name, actuation, planning), factors in warmup.items():
        if factors:
            print(f"{name} {actuation} {planning}: warm-up run(s), not counted: "
                  f"{', '.join(f'{f:.2f}' for f in factors)}x real time", file=sys.stderr)  # fmt: skip
    for repeat in range(args.runs):
        for key in keys:
            name, actuation, planning = key
            run = run_once(robots[name], simulations[name], actuation, planning, args.paced)
            run["yardstick_us"] = yardstick_us(robots[name])
            runs[key].append(run)
        print(f"run {repeat + 1}/{args.runs} done", file=sys.stderr)
    rows = []
    for (name, actuation, planning), robot_runs in runs.items():
        summaries = [summarise(run) for run in robot_runs]
        row = {"robot": name, "actuation": actuation, "planning": planning, "paced": args.paced, "strategy": "full",
               "tick_s": TICK_S, "mpc_every": MPC_EVERY, "impulse_ns": robot_runs[0]["impulse_ns"],
               "runs": len(summaries), "survived": all(not (run["fell"] or run["stepped"]) for run in robot_runs),
               "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
               "warmup_real_time_factor": warmup[name, actuation, planning]}  # fmt: skip
        for key in summaries[0]:
            values = [summary[key] for summary in summaries]
            row[key] = float(np.median(values))
            row[f"{key}_range"] = [float(min(values)), float(max(values))]
        row["mean_tick_over_yardstick"] = float(np.median([s["mean_tick_us"] / s["yardstick_us"] for s in summaries]))
        row["p99_over_median"] = float(np.median([s["all_p99_us"] / s["all_median_us"] for s in summaries]))
        for key in ("all_median_us", "all_p99_us", "all_max_us"):
            row[f"{key[:-3]}_over_yardstick"] = float(np.median([s[key] / s["yardstick_us"] for s in summaries]))
        row["targets"] = TARGETS.get(name)
        rows.append(row)
    ratios = {}
    if len(actuations) == 2:
        for name in robots:
            for planning in plannings:
                pairs = zip(runs[name, "torque", planning], runs[name, "position", planning])
                per_run = [float(np.mean(t["step_s"]) / np.mean(p["step_s"])) for t, p in pairs]
                ratios[f"{name} {planning}"] = {"median": float(np.median(per_run)), "runs": per_run}
    if args.stages:
        for row in rows:
            if row["planning"] == "inline":
                row["stages"] = stage_times(robots[row["robot"]], simulations[row["robot"]], row["actuation"])
    print_table(rows)
    for name, ratio in ratios.items():
        holds = ratio["median"] <= TORQUE_OVER_POSITION_TARGET
        runs_text = ", ".join(f"{r:.2f}" for r in ratio["runs"])
        print(f"{name}: torque / position mean tick {ratio['median']:.2f} (runs: {runs_text}); target <= "
              f"{TORQUE_OVER_POSITION_TARGET:g} -> {'holds' if holds else 'MISSED'}")  # fmt: skip
    print_deadlines(rows)
    if args.stages:
        print_stages(rows)
    for row in rows:
        if not row["survived"]:
            print(f"{row['robot']} {row['actuation']} fell or stepped in a run: its ticks include holding ones")
        targets = row["targets"]
        if targets and row["planning"] == "inline":
            checks = [
                ("MPC-tick median", row["median_us"], f"<= {targets['median_us']:.0f} µs",
                 row["median_us"] <= targets["median_us"]),
                ("mean tick", row["mean_tick_us"], f"<= {targets['mean_tick_us']:.0f} µs",
                 row["mean_tick_us"] <= targets["mean_tick_us"]),
                ("controller + simulation", row["real_time_factor"], f">= {targets['real_time_factor']:.0f}x real time",
                 row["real_time_factor"] >= targets["real_time_factor"]),
            ]  # fmt: skip
            for label, value, target, holds in checks:
                print(f"target {row['robot']} {row['actuation']} inline {label} {target}: {value:.1f} -> "
                      f"{'holds' if holds else 'MISSED'}")  # fmt: skip
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']})")  # fmt: skip
    if args.json:
        write_json_atomic(args.json, {"rows": rows, "torque_over_position": ratios})
        print(f"wrote {args.json}")
    return 0


def _real_time_factor(run: dict) -> float:
    return run["simulated_s"] / run["wall_s"]


def stage_times(robot: dipmpc.Humanoid, simulation: Simulation, actuation: str) -> dict:
    """One run with each stage of the loop timed: per stage, its calls, median per call and mean per tick (µs).

    The stages are wrapped on the instances (a fraction of a µs each), so this run is not the timed ones above.
    """
    controller = controller_for(robot, actuation)  # inline: the MPC's stages run in this process
    times: dict[str, list[float]] = {}

    def timed(owner, method: str, stage: str) -> None:
        inner = getattr(owner, method)
        times[stage] = calls = []

        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            result = inner(*args, **kwargs)
            calls.append(time.perf_counter() - start)
            return result

        setattr(owner, method, wrapper)

    ik = controller.ik
    if controller.torque_mode:  # the planning tick maps the pendulum from the inverse dynamics' pass
        stages = [(controller.dynamics, "pendulum_state", "pendulum state (planning ticks)")]
    else:
        stages = [(controller.robot, "pendulum_state", "pendulum state (planning ticks)")]
    stages += [
        (controller.mpc, "solve", "MPC (both planes)"),
        (controller, "_planned_sub_coms", "plan's sub-CoM targets"),
    ]
    if controller.torque_mode:
        stages += [
            (controller, "_planned_trunk_motion", "plan's trunk motion"),
            (controller.dynamics, "update", "dynamics state (one pass)"),
            (controller.observer, "update", "external-wrench observer"),
            (ik, "solve", "whole-body IK (reference motion)"),
            (controller.dynamics, "solve", "torque QP"),
        ]
    else:
        stages += [
            (ik, "shared_kinematics", "kinematics at the measured q"),
            (ik, "solve", "whole-body IK"),
            (ik, "accelerations", "acceleration QP"),
            (ik, "feedforward", "inverse dynamics and contacts"),
            (ik, "foot_hold", "foot hold"),
        ]
    stages += [
        (controller, "step", "controller tick (all of the above)"),
        (simulation, "step", "simulation step"),
    ]
    for owner, method, stage in stages:
        timed(owner, method, stage)
    ticks = round((STAND_S + PUSH_S + AFTER_S) / TICK_S)
    try:
        simulation.reset()
        simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
        force_n = push_force_n(robot)
        for tick in range(ticks):
            if tick == round(STAND_S / TICK_S):
                simulation.push(np.array([force_n, 0.0, 0.0]), PUSH_S)
            command = controller.step(simulation.q, simulation.v)
            simulation.step(command.tau_ff, command.q_ref, command.v_ref)
    finally:
        for owner, method, _ in stages:
            delattr(owner, method)  # the class's method again
    return {stage: {"calls": len(calls), "median_us": float(np.median(calls) * 1e6) if calls else 0.0,
                    "per_tick_us": float(np.sum(calls) / ticks * 1e6)}
            for stage, calls in times.items()}  # fmt: skip


def print_deadlines(rows) -> None:
    """Every tick, planning ones included: the distribution, the shares over the deadlines, and each figure as a
    multiple of the yardstick; then the deadline targets, each ratio from the same runs."""
    print("\nAll ticks, planning ones included (µs, median of runs; x: multiple of the yardstick in the same runs)")
    over = "  ".join(f"{'> ' + f'{d / 1000:g} ms':>8}" for d in DEADLINES_US)
    print(f"{'robot':<6} {'actuation':<9} {'planning':<10} {'median':>14} {'p99':>14} {'max':>15} {over}  "
          f"{'p99/median':>10} {'mean/yard':>9}")  # fmt: skip
    for row in rows:
        shares = "  ".join(f"{100 * row[f'share_over_{d:.0f}_us']:>7.1f}%" for d in DEADLINES_US)
        print(f"{row['robot']:<6} {row['actuation']:<9} {row['planning']:<10} "
              f"{row['all_median_us']:>6.0f} ({row['all_median_over_yardstick']:>4.0f}x) "
              f"{row['all_p99_us']:>6.0f} ({row['all_p99_over_yardstick']:>4.0f}x) "
              f"{row['all_max_us']:>6.0f} ({row['all_max_over_yardstick']:>5.0f}x) {shares}  "
              f"{row['p99_over_median']:>10.2f} {row['mean_tick_over_yardstick']:>9.1f}")  # fmt: skip
    for row in rows:
        for label, value, limit in (("p99 / median tick", row["p99_over_median"], DEADLINE_TARGETS["p99_over_median"]),
                                    ("mean tick / yardstick", row["mean_tick_over_yardstick"],
                                     DEADLINE_TARGETS["mean_over_yardstick"])):  # fmt: skip
            print(f"target {row['robot']} {row['actuation']} {row['planning']} {label} <= {limit:g}: {value:.2f} -> "
                  f"{'holds' if value <= limit else 'MISSED'}")  # fmt: skip


def print_stages(rows) -> None:
    for row in rows:
        if "stages" not in row:  # background planning: the MPC's stages run in the worker
            continue
        print(f"\n{row['robot']} {row['actuation']}: stages of the loop (one instrumented run; µs; yardstick "
              f"{row['yardstick_us']:.1f} µs)")  # fmt: skip
        print(f"  {'stage':<38} {'calls':>6} {'median/call':>12} {'mean/tick':>10}")
        for stage, timing in row["stages"].items():
            print(f"  {stage:<38} {timing['calls']:>6} {timing['median_us']:>12.1f} {timing['per_tick_us']:>10.1f}")


def print_table(rows) -> None:
    print(f"\nBalanceController('full') at {1 / TICK_S:.0f} Hz, MPC every {MPC_EVERY} ticks; µs, median of runs "
          "[range]; yardstick: Pinocchio computeAllTerms in the same runs")  # fmt: skip
    print(f"{'robot':<6} {'actuation':<9} {'planning':<10} {'MPC tick median':>20} {'MPC tick p99':>20} {'other tick median':>18} "
          f"{'mean tick':>18} {'sim step':>9} {'x real time':>16} {'yardstick':>10} {'mean/yard':>10}")  # fmt: skip

    def cell(row, key, digits=0):
        low, high = row[f"{key}_range"]
        return f"{row[key]:.{digits}f} [{low:.{digits}f}-{high:.{digits}f}]"

    for row in rows:
        print(f"{row['robot']:<6} {row['actuation']:<9} {row['planning']:<10} {cell(row, 'median_us'):>20} {cell(row, 'p99_us'):>20} "
              f"{cell(row, 'other_median_us'):>18} {cell(row, 'mean_tick_us'):>18} {row['mean_sim_step_us']:>9.0f} "
              f"{cell(row, 'real_time_factor', 2):>16} {row['yardstick_us']:>10.1f} "
              f"{row['mean_tick_over_yardstick']:>10.1f}")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
