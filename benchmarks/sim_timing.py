"""Time of one ``Simulation.step`` per robot, beside a bare ``mujoco.mj_step`` on the same model in the same run.

Both loops hold the standing posture with the simulation's joint impedance (kp = 10 x effort limit, kd = 0.05 s x
kp), so that they simulate the same contacts; only the call being measured is timed. The difference is the Python
overhead of the simulation (torques and references in, push and fall/foot monitoring); reading the state back in
Pinocchio's conventions (``q`` and ``v``) is timed apart.

    python benchmarks/sim_timing.py [--robots talos g1] [--runs 7] [--steps 1000] [--json FILE]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

import dipmpc
from dipmpc.atomic import write_json_atomic
from dipmpc.sim import Simulation

KP_PER_EFFORT, KD_PER_KP_S = 10.0, 0.05


def hold_posture(sim: Simulation) -> np.ndarray:
    """Set the posture-holding gains; return the joint references (the standing posture)."""
    kp = KP_PER_EFFORT * sim.mujoco_humanoid.effort_limits_nm
    sim.set_joint_gains(kp, KD_PER_KP_S * kp)
    return sim.robot.q_standing[7:].copy()


def time_simulation(sim: Simulation, steps: int) -> tuple[float, float]:
    """Mean µs of ``Simulation.step`` and of reading ``q`` and ``v``, over ``steps`` steps from standing."""
    sim.reset()
    q_ref = hold_posture(sim)
    tau = np.zeros_like(q_ref)
    step_s = read_s = 0.0
    clock = time.perf_counter
    for _ in range(steps):
        start = clock()
        sim.q, sim.v  # what a controller reads every tick
        before = clock()
        sim.step(tau, q_ref)
        step_s += clock() - before
        read_s += before - start
    return step_s / steps * 1e6, read_s / steps * 1e6


def time_bare(sim: Simulation, steps: int) -> float:
    """Mean µs of ``mujoco.mj_step`` on the simulation's model and gains, over ``steps`` steps from standing."""
    sim.reset()
    q_ref = hold_posture(sim)
    model, data = sim.model, mujoco.MjData(sim.model)
    data.qpos[:], data.qvel[:] = sim.data.qpos, sim.data.qvel
    data.ctrl[sim.mujoco_humanoid.impedance_actuator_ids] = q_ref
    step_s = 0.0
    clock = time.perf_counter
    for _ in range(steps):
        before = clock()
        mujoco.mj_step(model, data)
        step_s += clock() - before
    return step_s / steps * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--runs", type=int, default=7, help="runs per robot; the medians are over runs")
    parser.add_argument("--steps", type=int, default=1000, help="steps per run (1 ms each)")
    parser.add_argument("--json", type=Path, help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    rows = []
    for name in args.robots:
        sim = Simulation(dipmpc.load_robot(name))
        time_simulation(sim, args.steps)  # warm-up
        runs = [(*time_simulation(sim, args.steps), time_bare(sim, args.steps)) for _ in range(args.runs)]
        step_us, read_us, bare_us = (float(np.median(column)) for column in zip(*runs))
        rows.append({
            "robot": name,
            "nv": sim.robot.model.nv,
            "step_median_us": step_us,
            "mj_step_median_us": bare_us,
            "overhead_us": step_us - bare_us,
            "read_state_median_us": read_us,
            "runs": args.runs,
            "steps_per_run": args.steps,
        })  # fmt: skip
    print(f"{'robot':<7} {'nv':>3} {'step µs':>8} {'mj_step µs':>11} {'overhead µs':>12} {'q+v µs':>7}")
    for row in rows:
        print(
            f"{row['robot']:<7} {row['nv']:>3} {row['step_median_us']:>8.1f} {row['mj_step_median_us']:>11.1f} "
            f"{row['overhead_us']:>12.1f} {row['read_state_median_us']:>7.1f}"
        )
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
