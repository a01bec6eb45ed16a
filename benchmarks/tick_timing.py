"""Per-tick time of the robot-loop balance controller, ``BalanceController.step``, in MuJoCo, for talos and g1.

Each run stands the robot 1 s in its standing posture, pushes its torso forward for 0.1 s with half its analytic
ankle bound (DESIGN §6; a moderate push, below the 0.6 x the controller must survive) and goes on 1.9 s, under the
``full`` controller at a 1 kHz tick with the MPC every 10th tick; the simulation applies the command's joint
impedance. Measured per tick with ``time.perf_counter``: ``BalanceController.step`` (mapping, MPC when it runs,
whole-body IK, impedance references and feed-forward) and ``Simulation.step``. Reported: the median and p99 of
the ticks in which the MPC ran (its plan changed), of the other ticks, the mean tick over the run, the mean
simulation step, and the real-time factor of controller plus simulation (simulated time over the loop's wall time).
Numbers are medians over ``--runs`` runs, with the range over runs. Before them, one run per robot is not counted
(``--warmup``): a process's first run also loads the compiled kernels from their cache and builds the QP solvers'
workspaces, a one-time cost of ~0.5-1 s that is printed apart (``warmup_real_time_factor`` in the JSON).

BLAS runs single-threaded, as in a real-time loop (on this loaded two-core machine OpenBLAS's worker threads
stall calls by a scheduler slice, ~4 ms); set ``OPENBLAS_NUM_THREADS`` to measure otherwise.

Targets (issue 6), talos: MPC-tick median <= 1 ms, mean tick <= 300 µs, controller + simulation >= 3x real time.

    python benchmarks/tick_timing.py [--robots talos g1] [--runs 3] [--json FILE] [--stages]

``--stages`` adds one instrumented run per robot that times each stage of a tick (pendulum state, MPC, the plan's
sub-CoM targets, kinematics, IK, acceleration QP, inverse dynamics, foot hold, the simulation step).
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

import dipmpc  # noqa: E402
from dipmpc.atomic import write_json_atomic  # noqa: E402
from dipmpc.bounds import ankle_bound_ns, push_geometry  # noqa: E402
from dipmpc.controller import BalanceController  # noqa: E402
from dipmpc.sim import Simulation  # noqa: E402

TICK_S = 1e-3
MPC_EVERY = 10
STAND_S, PUSH_S, AFTER_S = 1.0, 0.1, 1.9
PUSH_FRACTION_OF_ANKLE_BOUND = 0.5
TARGETS = {"talos": {"median_us": 1000.0, "mean_tick_us": 300.0, "real_time_factor": 3.0}}


def run_once(robot: dipmpc.Humanoid, simulation: Simulation) -> dict:
    """One stand-push-recover run; per-tick times in seconds and whether the robot stood it."""
    controller = BalanceController(robot, "full", tick_s=TICK_S, mpc_every=MPC_EVERY)
    simulation.reset()
    simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    force_n = PUSH_FRACTION_OF_ANKLE_BOUND * ankle_bound_ns(push_geometry(robot, "forward"), PUSH_S) / PUSH_S
    ticks = round((STAND_S + PUSH_S + AFTER_S) / TICK_S)
    push_tick = round(STAND_S / TICK_S)
    step_s, sim_s = np.empty(ticks), np.empty(ticks)
    planned = np.zeros(ticks, dtype=bool)
    plan = None
    loop_start = time.perf_counter()
    for tick in range(ticks):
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


def summarise(run: dict) -> dict:
    mpc_us, other_us = run["step_s"][run["planned"]] * 1e6, run["step_s"][~run["planned"]] * 1e6
    return {
        "median_us": float(np.median(mpc_us)),
        "p99_us": float(np.percentile(mpc_us, 99)),
        "other_median_us": float(np.median(other_us)),
        "other_p99_us": float(np.percentile(other_us, 99)),
        "mean_tick_us": float(np.mean(run["step_s"]) * 1e6),
        "mean_sim_step_us": float(np.mean(run["sim_s"]) * 1e6),
        "real_time_factor": run["simulated_s"] / run["wall_s"],
        "mpc_ticks": int(run["planned"].sum()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--runs", type=int, default=3, help="runs per robot (interleaved between robots)")
    parser.add_argument("--warmup", type=int, default=1, help="uncounted runs per robot first (default: 1)")
    parser.add_argument("--json", type=Path, help="write one row per robot to this JSON file")
    parser.add_argument("--stages", action="store_true",
                        help="after the timed runs, one instrumented run per robot timing each stage of a tick")
    args = parser.parse_args(argv)
    robots = {name: dipmpc.load_robot(name) for name in args.robots}
    simulations = {name: Simulation(robot, TICK_S) for name, robot in robots.items()}
    runs = {name: [] for name in robots}
    warmup = {name: [] for name in robots}
    for _ in range(args.warmup):
        for name, robot in robots.items():
            warmup[name].append(summarise(run_once(robot, simulations[name]))["real_time_factor"])
    for name, factors in warmup.items():
        if factors:
            print(f"{name}: warm-up run(s), not counted: {', '.join(f'{f:.2f}' for f in factors)}x real time",
                  file=sys.stderr)  # fmt: skip
    for repeat in range(args.runs):
        for name, robot in robots.items():
            runs[name].append(run_once(robot, simulations[name]))
        print(f"run {repeat + 1}/{args.runs} done", file=sys.stderr)
    rows = []
    for name, robot_runs in runs.items():
        summaries = [summarise(run) for run in robot_runs]
        row = {"robot": name, "strategy": "full", "tick_s": TICK_S, "mpc_every": MPC_EVERY,
               "impulse_ns": robot_runs[0]["impulse_ns"], "runs": len(summaries),
               "survived": all(not (run["fell"] or run["stepped"]) for run in robot_runs),
               "blas_threads": os.environ["OPENBLAS_NUM_THREADS"], "warmup_real_time_factor": warmup[name]}  # fmt: skip
        for key in summaries[0]:
            values = [summary[key] for summary in summaries]
            row[key] = float(np.median(values))
            row[f"{key}_range"] = [float(min(values)), float(max(values))]
        row["targets"] = TARGETS.get(name)
        rows.append(row)
    if args.stages:
        for row in rows:
            row["stages"] = stage_times(robots[row["robot"]], simulations[row["robot"]])
    print_table(rows)
    if args.stages:
        print_stages(rows)
    for row in rows:
        if not row["survived"]:
            print(f"{row['robot']} fell or stepped in a run: its ticks include holding ones")
        targets = row["targets"]
        if targets:
            checks = [
                ("MPC-tick median", row["median_us"], f"<= {targets['median_us']:.0f} µs",
                 row["median_us"] <= targets["median_us"]),
                ("mean tick", row["mean_tick_us"], f"<= {targets['mean_tick_us']:.0f} µs",
                 row["mean_tick_us"] <= targets["mean_tick_us"]),
                ("controller + simulation", row["real_time_factor"], f">= {targets['real_time_factor']:.0f}x real time",
                 row["real_time_factor"] >= targets["real_time_factor"]),
            ]  # fmt: skip
            for label, value, target, holds in checks:
                print(f"target {row['robot']} {label} {target}: {value:.1f} -> {'holds' if holds else 'MISSED'}")
    print(f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']})")  # fmt: skip
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    return 0


def stage_times(robot: dipmpc.Humanoid, simulation: Simulation) -> dict:
    """One run with each stage of the loop timed: per stage, its calls, median per call and mean per tick (µs).

    The stages are wrapped on the instances (a fraction of a µs each), so this run is not the timed ones above.
    """
    controller = BalanceController(robot, "full", tick_s=TICK_S, mpc_every=MPC_EVERY)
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
    stages = [
        (controller.robot, "pendulum_state", "pendulum state (planning ticks)"),
        (controller.mpc, "solve", "MPC (both planes)"),
        (controller, "_planned_sub_coms", "plan's sub-CoM targets"),
        (ik, "shared_kinematics", "kinematics at the measured q"),
        (ik, "solve", "whole-body IK"),
        (ik, "accelerations", "acceleration QP"),
        (ik, "feedforward", "inverse dynamics and contacts"),
        (ik, "foot_hold", "foot hold"),
        (controller, "step", "controller tick (all of the above)"),
        (simulation, "step", "simulation step"),
    ]
    for owner, method, stage in stages:
        timed(owner, method, stage)
    try:
        simulation.reset()
        simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
        force_n = PUSH_FRACTION_OF_ANKLE_BOUND * ankle_bound_ns(push_geometry(robot, "forward"), PUSH_S) / PUSH_S
        ticks = round((STAND_S + PUSH_S + AFTER_S) / TICK_S)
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


def print_stages(rows) -> None:
    for row in rows:
        print(f"\n{row['robot']}: stages of the loop (one instrumented run; µs)")
        print(f"  {'stage':<38} {'calls':>6} {'median/call':>12} {'mean/tick':>10}")
        for stage, timing in row["stages"].items():
            print(f"  {stage:<38} {timing['calls']:>6} {timing['median_us']:>12.1f} {timing['per_tick_us']:>10.1f}")


def print_table(rows) -> None:
    print(f"\nBalanceController('full') at {1 / TICK_S:.0f} Hz, MPC every {MPC_EVERY} ticks; µs, median of runs [range]")
    print(f"{'robot':<6} {'MPC tick median':>20} {'MPC tick p99':>20} {'other tick median':>18} {'mean tick':>18} "
          f"{'sim step':>9} {'x real time':>16}")  # fmt: skip

    def cell(row, key, digits=0):
        low, high = row[f"{key}_range"]
        return f"{row[key]:.{digits}f} [{low:.{digits}f}-{high:.{digits}f}]"

    for row in rows:
        print(f"{row['robot']:<6} {cell(row, 'median_us'):>20} {cell(row, 'p99_us'):>20} "
              f"{cell(row, 'other_median_us'):>18} {cell(row, 'mean_tick_us'):>18} {row['mean_sim_step_us']:>9.0f} "
              f"{cell(row, 'real_time_factor', 2):>16}")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
