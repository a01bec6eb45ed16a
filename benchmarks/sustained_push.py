"""Steady pushes: the largest horizontal force at the torso a robot bears for seconds, and how it leans under it.

Per robot, direction and strategy, a bisection over the force ``F`` of the trial "stand ``--settle`` s, then ``F`` at
the torso held for ``--hold`` s, then ``--release`` s more without it": survived when the robot neither falls nor
steps (``docs/protocol.md``) in any of it. Beside it the static limit ``m g δ / h``
(:func:`dipmpc.bounds.static_push_limit_n`: δ from the standing CoM's ground projection to the support's edge
along the push, ``h`` the push's height above the ground), the force the CoP at the support's edge bears with the
CoM where it stands.

At rest under a steady force the CoM of a body whose CoP stays under its standing CoM sits ``F h / (m g)`` from
there against the force: the static lean. The table gives, for the trials at ``0.8`` of the static limit and at the
largest force survived, the CoM's mean displacement against the force over the hold's last 0.5 s (from the pushed
point's actual height) as a share of that lean. ``com`` (the torque QP holding the standing CoM) does not lean
by design; the MPC strategies lean into a push that lasts.

MuJoCo's friction is a soft constraint: under a steady horizontal force a sole creeps at a rate in proportion to
it (G1 under 38 N: 2.2 mm/s), and the protocol's 5 mm step rule would count seconds of that creep as a step. The
trials here run MuJoCo's no-slip post-solver (``--noslip-iterations``, :class:`dipmpc.sim.ModelOptions`), which
removes the creep and leaves a foot pushed beyond its friction free to slide; ``--noslip-iterations 0`` measures
without it.

    python benchmarks/sustained_push.py [--robots talos g1] [--directions forward backward left right]
        [--strategies full com] [--noslip-iterations 5] [--workers 2] [--json docs/sustained_push.json]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
from tqdm import tqdm

import dipmpc
from dipmpc.atomic import write_json_atomic
from dipmpc.bench.push_recovery import default_workers
from dipmpc.bounds import direction_plane, push_geometry, static_push_limit_n
from dipmpc.push import DEFAULT_SETTLE_S, direction_degrees, run_push
from dipmpc.sim import ModelOptions, Simulation

# Targets of the MPC strategies: the largest force survived at least this share of the static limit, and at rest
# under that share of it the CoM within this share of the static lean.
TARGET_FORCE_SHARE = 0.8
LEAN_TOLERANCE = 0.15
MPC_STRATEGIES = ("ankle", "hip", "full")
LEAN_WINDOW_S = 0.5
_robots: dict[str, dipmpc.Humanoid] = {}
_simulations: dict[tuple[str, int], Simulation] = {}


def _robot(name: str) -> dipmpc.Humanoid:
    if name not in _robots:
        _robots[name] = dipmpc.load_robot(name)
    return _robots[name]


def _simulation(name: str, noslip_iterations: int) -> Simulation:
    """A worker's simulation of robot ``name``, built once (each trial resets it)."""
    key = (name, noslip_iterations)
    if key not in _simulations:
        _simulations[key] = Simulation(_robot(name), options=ModelOptions(noslip_iterations=noslip_iterations))
    return _simulations[key]


def static_limit_n(robot: dipmpc.Humanoid, direction: str) -> float:
    """The static limit (N) of a push at the benchmark's push point (the torso) in ``direction``."""
    height_m = float(robot.push_point(robot.q_standing)[2])
    return static_push_limit_n(push_geometry(robot, direction, push_height_m=height_m))


def steady_trial(name: str, strategy: str, direction: str, force_n: float, hold_s: float, release_s: float,
                 settle_s: float, noslip_iterations: int) -> dict:  # fmt: skip
    """One trial: survived?, and the CoM's mean displacement against the force over the hold's last
    ``LEAN_WINDOW_S`` beside the static lean ``F h / (m g)`` (m)."""
    robot = _robot(name)
    radians = math.radians(direction_degrees(direction))
    along = np.array([math.cos(radians), math.sin(radians)])
    before, during, heights = [], [], []
    window = (settle_s + hold_s - LEAN_WINDOW_S, settle_s + hold_s)

    def on_tick(tick) -> None:
        if settle_s - 0.1 <= tick.time_s < settle_s:
            before.append(robot.com(tick.q)[:2])
        elif window[0] <= tick.time_s < window[1]:
            during.append(robot.com(tick.q)[:2])
            heights.append(tick.push_point_m[2])

    result = run_push(robot, strategy, force_n * hold_s, direction, hold_s, settle_s=settle_s, observe_s=release_s,
                      simulation=_simulation(name, noslip_iterations), on_tick=on_tick)  # fmt: skip
    row = {"force_n": force_n, "survived": result.survived, "failure": result.failure}
    if during and before:
        displacement = -float(along @ (np.mean(during, axis=0) - np.mean(before, axis=0)))
        static_lean = force_n * float(np.mean(heights)) / (robot.total_mass_kg * 9.81)
        row.update(com_lean_m=displacement, static_lean_m=static_lean,
                   lean_share=displacement / static_lean if static_lean > 0 else None)  # fmt: skip
    return row


def showcase_trace(name: str, strategy: str, direction: str, force_n: float, hold_s: float, release_s: float,
                   settle_s: float, noslip_iterations: int) -> dict:  # fmt: skip
    """One trial's CoM and CoP along the push (m, from the CoM before it), the force the controller's observer
    estimates and the applied one (N, along the push), every 10 ms."""
    robot = _robot(name)
    radians = math.radians(direction_degrees(direction))
    along = np.array([math.cos(radians), math.sin(radians)])
    rows = []

    def on_tick(tick) -> None:
        if round(tick.time_s * 1000) % 10 == 0:
            cop = np.nan if tick.cop_m is None else float(along @ np.asarray(tick.cop_m)[:2])
            rows.append((tick.time_s, float(along @ robot.com(tick.q)[:2]), cop,
                         float(along @ tick.command.external_force_n[:2]), float(along @ tick.push_force_n[:2])))

    run_push(robot, strategy, force_n * hold_s, direction, hold_s, settle_s=settle_s, observe_s=release_s,
             simulation=_simulation(name, noslip_iterations), on_tick=on_tick)  # fmt: skip
    time_s, com, cop, estimate, applied = (np.array(column) for column in zip(*rows))
    start = com[np.searchsorted(time_s, settle_s) - 1]
    return {"time_s": time_s.tolist(), "com_m": (com - start).tolist(), "cop_m": (cop - start).tolist(),
            "estimated_force_n": estimate.tolist(), "applied_force_n": applied.tolist()}  # fmt: skip


def plot_showcase(traces: dict, name: str, direction: str, force_n: float, static_lean_m: float, path: str) -> None:
    """CoM and CoP along the push under each strategy, with the static lean, above the force and its estimate."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 5.5), layout="constrained")
    motion, force = figure.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    for (strategy, trace), color in zip(traces.items(), ("tab:blue", "tab:orange", "tab:green")):
        motion.plot(trace["time_s"], 1e3 * np.array(trace["com_m"]), color=color, label=f"{strategy}: CoM")
        motion.plot(trace["time_s"], 1e3 * np.array(trace["cop_m"]), color=color, alpha=0.5, linestyle=":",
                    label=f"{strategy}: CoP")  # fmt: skip
        force.plot(trace["time_s"], trace["estimated_force_n"], color=color, label=f"{strategy}: observer")
    first = next(iter(traces.values()))
    force.plot(first["time_s"], first["applied_force_n"], color="black", linewidth=0.8, label="applied")
    motion.axhline(-1e3 * static_lean_m, color="gray", linestyle="--", linewidth=0.8, label="static lean")
    motion.set_ylabel("along the push (mm)")
    motion.set_title(f"{name}, {force_n:.0f} N held at the torso, pushed {direction}")
    motion.legend(fontsize=7, ncols=2)
    force.set_ylabel("force (N)")
    force.set_xlabel("time (s)")
    force.legend(fontsize=7)
    figure.savefig(path, dpi=110)


def bisect_cell(pool, name, strategy, direction, limit_n, args, progress) -> dict:
    """Largest force survived by bisection in ``[0, 1.5 limit]`` to ``2.5 %`` of the limit, starting at the target
    force; every trial kept."""
    trials = []

    def run(force_n: float) -> bool:
        row = pool.submit(steady_trial, name, strategy, direction, force_n, args.hold, args.release, args.settle,
                          args.noslip_iterations).result()  # fmt: skip
        trials.append(row)
        progress.update(1)
        return row["survived"]

    target = TARGET_FORCE_SHARE * limit_n
    low, high = (target, 1.5 * limit_n) if run(target) else (0.0, target)
    while high - low > 0.025 * limit_n:
        middle = 0.5 * (low + high)
        low, high = (middle, high) if run(middle) else (low, middle)
    best = max((t for t in trials if t["survived"]), key=lambda t: t["force_n"], default=None)
    first_failure = min((t for t in trials if not t["survived"]), key=lambda t: t["force_n"], default=None)
    at_target = next(t for t in trials if t["force_n"] == target)
    return {"robot": name, "strategy": strategy, "direction": direction, "static_limit_n": limit_n,
            "largest_force_n": low, "ratio": low / limit_n, "at_target": at_target, "at_largest": best,
            "first_failure": None if first_failure is None else first_failure["failure"],
            "trials": sorted(trials, key=lambda t: t["force_n"])}  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=["talos", "g1"])
    parser.add_argument("--directions", nargs="+", default=["forward", "backward", "left", "right"])
    parser.add_argument("--strategies", nargs="+", default=["full", "com"])
    parser.add_argument("--hold", type=float, default=3.0, help="how long the force is held (s)")
    parser.add_argument("--release", type=float, default=1.0, help="watching after the force stops (s)")
    parser.add_argument("--settle", type=float, default=DEFAULT_SETTLE_S, help="standing before the push (s)")
    parser.add_argument("--noslip-iterations", type=int, default=5,
                        help="MuJoCo's no-slip post-solver iterations (0: none; see above)")  # fmt: skip
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("--plot", metavar="PNG", help="also plot one trial per strategy: the first robot pushed in "
                        "the first direction with 0.8 of its static limit")  # fmt: skip
    args = parser.parse_args(argv)
    for direction in args.directions:
        direction_plane(direction)  # a clear error for a bad direction before any trial runs
    start = time.perf_counter()
    cells = [(r, s, d) for r in args.robots for d in args.directions for s in args.strategies]
    limits = {(r, d): static_limit_n(_robot(r), d) for r in args.robots for d in args.directions}
    rows = []
    # Cells run one after the other, each a chain of trials: one worker per cell at a time.
    with ProcessPoolExecutor(max_workers=args.workers) as pool, tqdm(desc="trials", unit="trial") as progress:
        with ThreadPoolExecutor(max_workers=args.workers) as cells_pool:
            futures = [cells_pool.submit(bisect_cell, pool, r, s, d, limits[r, d], args, progress) for r, s, d in cells]
            rows = [future.result() for future in futures]
    print(f"\nSteady push at the torso held {args.hold:g} s, then {args.release:g} s released (MuJoCo no-slip "
          f"iterations {args.noslip_iterations}); static limit m g δ / h")  # fmt: skip
    print(f"{'robot':8} {'direction':9} {'strategy':8} {'limit N':>8} {'largest N':>9} {'ratio':>6} "
          f"{'lean@0.8':>8} {'lean@max':>8}  first failure")  # fmt: skip
    for row in rows:
        def share(trial):
            value = None if trial is None else trial.get("lean_share")
            return "-" if value is None else f"{value if abs(value) >= 0.005 else 0.0:.2f}"

        print(f"{row['robot']:8} {row['direction']:9} {row['strategy']:8} {row['static_limit_n']:8.1f} "
              f"{row['largest_force_n']:9.1f} {row['ratio']:6.2f} {share(row['at_target']):>8} "
              f"{share(row['at_largest']):>8}  {row['first_failure'] or ''}")  # fmt: skip
    missed = []
    for row in (row for row in rows if row["strategy"] in MPC_STRATEGIES):
        cell = f"{row['robot']} {row['direction']} {row['strategy']}"
        if row["ratio"] < TARGET_FORCE_SHARE:
            missed.append(f"{cell}: bears {row['ratio']:.2f} of the static limit (target {TARGET_FORCE_SHARE})")
        lean = row["at_target"].get("lean_share")
        if lean is None or abs(lean - 1.0) > LEAN_TOLERANCE:
            shown = "-" if lean is None else f"{lean if abs(lean) >= 0.005 else 0.0:.2f}"
            missed.append(f"{cell}: leans {shown} of the static lean under {TARGET_FORCE_SHARE} of the limit "
                          f"(target 1 ± {LEAN_TOLERANCE})")  # fmt: skip
    print("targets met" if not missed else "targets missed:\n  " + "\n  ".join(missed))
    if args.plot:
        name, direction = args.robots[0], args.directions[0]
        force_n = TARGET_FORCE_SHARE * limits[name, direction]
        robot = _robot(name)
        soles_m = np.mean([sole.translation[2] for sole in robot.sole_placements(robot.q_standing)])
        height_m = float(robot.push_point(robot.q_standing)[2] - soles_m)
        static_lean_m = force_n * height_m / (robot.total_mass_kg * 9.81)
        traces = {strategy: showcase_trace(name, strategy, direction, force_n, args.hold, args.release, args.settle,
                                           args.noslip_iterations) for strategy in args.strategies}  # fmt: skip
        plot_showcase(traces, name, direction, force_n, static_lean_m, args.plot)
        print(f"plotted {args.plot}")
    wall_s = time.perf_counter() - start
    print(f"lean@: the CoM's displacement against the force at rest under it, as a share of the static lean "
          f"F h / (m g); {wall_s:.0f} s")  # fmt: skip
    if args.json:
        write_json_atomic(args.json, {"command": " ".join(["python", "benchmarks/sustained_push.py", *sys.argv[1:]]),
                                      "hold_s": args.hold, "release_s": args.release, "settle_s": args.settle,
                                      "noslip_iterations": args.noslip_iterations,
                                      "target_force_share": TARGET_FORCE_SHARE, "lean_tolerance": LEAN_TOLERANCE,
                                      "targets_missed": missed, "rows": rows, "wall_time_s": wall_s})
    return 0


if __name__ == "__main__":
    sys.exit(main())
