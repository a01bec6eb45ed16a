"""Solve time of the balance MPC per tick, ``BalanceMPC.solve`` (both planes), per QP back-end, strategy and horizon.

The states are those a robot loop would plan from: per plane, the nonlinear template pendulum of the robot stands
0.2 s, takes a 0.1 s push of 0.8 x its analytic ankle bound (forward in the sagittal plane, to the left in the
frontal one) and recovers for 1.7 s under the ``full`` MPC, sampled every 10 ms (the MPC's rate in the robot loop
at 1 kHz with ``mpc_every=10``). Each measurement replays that sequence of both planes' states through a fresh
``BalanceMPC`` - so the warm start and what a plan carries to the next tick build up as in a robot loop - and times
every call. The first call of a replay starts from nothing (a robot loop pays it once, at start-up) and is reported
apart; the median and p99 are over the other calls of all replays. Replays of all measurements are interleaved so
that they share the machine's load (two cores shared with others); the spread column gives the range of the
per-replay medians.

Back-ends: ``proxsuite-warm`` (the dense ProxQP workspace, warm-started from the previous solution),
``proxsuite-cold`` (the same, from zero) and ``daqp``, ``quadprog``, ``osqp`` through qpsolvers (cold). osqp takes
~100x longer and is replayed once (``--osqp-repeats``). Each plane uses the strategy :func:`plane_strategies`
gives it (``full`` plans the mass shifts in the sagittal plane, its frontal plane is ``hip``).

BLAS runs single-threaded, as in a real-time loop: on this loaded two-core machine OpenBLAS's worker threads stall
one call in five by a scheduler slice (~4 ms), which then dominates the p99. Set ``OPENBLAS_NUM_THREADS`` to
measure otherwise.

Targets: ``full``, both planes, 1 s horizon, proxsuite warm: median <= 300 µs (``standing``), <= 1 ms
(``nonlinear``, whose QPs are ProxQP's only). With ``--mpc`` other than ``standing``, the same measurements of
``standing`` take turns with it, replay by replay, and the ratio of their medians is printed: the machine's load
moves both alike.

    python benchmarks/mpc_timing.py [--robot talos] [--strategies full hip ankle] [--horizons 0.5 1.0 1.5]
                                    [--repeats 5] [--mpc standing] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

# Before NumPy loads OpenBLAS (see the module docstring).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import dipmpc  # noqa: E402
from dipmpc.atomic import write_json_atomic  # noqa: E402
from dipmpc.bounds import ankle_bound_ns, push_geometry  # noqa: E402
from dipmpc.limits import planar_limits  # noqa: E402
from dipmpc.mpc import CONFIGURATIONS, PLANES, BalanceMPC, PlanarMPC, PlanStatus, plane_strategies  # noqa: E402
from dipmpc.template import Push, TemplateSimulator  # noqa: E402

BACKENDS = {"proxsuite-warm": "proxsuite", "proxsuite-cold": "proxsuite-cold", "daqp": "daqp", "quadprog": "quadprog",
            "osqp": "osqp"}  # fmt: skip
PUSH_DIRECTIONS = {"sagittal": "forward", "frontal": "left"}
CONTROL_PERIOD_S = 0.01
STAND_S, PUSH_S, RECOVER_S = 0.2, 0.1, 1.7
PUSH_FRACTION_OF_ANKLE_BOUND = 0.8
# The MPC runs every 10th 1 ms tick: at 300 µs a planning tick still fits in the tick with the rest of the loop. The
# nonlinear configuration's target is its own (median per configuration, µs).
TARGET = {"backend": "proxsuite-warm", "strategy": "full", "horizon_s": 1.0}
TARGET_MEDIAN_US = {"standing": 300.0, "nonlinear": 1000.0}
# The QP back-ends each configuration can use (the nonlinear MPC solves its QPs with ProxQP only).
CONFIGURATION_BACKENDS = {"nonlinear": ("proxsuite-warm",)}


def recorded_states(robot: dipmpc.Humanoid) -> list[dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Both planes' pendulum states ``{plane: (q, dq)}`` every control period of a pushed template run."""
    standing = robot.pendulum_state(robot.q_standing)
    per_plane = {}
    for plane in PLANES:
        params, limits, nominal = robot.pendulum_parameters[plane], planar_limits(robot, plane), standing.plane(plane).q
        mpc = PlanarMPC(params, limits, nominal, "full", control_period_s=CONTROL_PERIOD_S)
        impulse_ns = PUSH_FRACTION_OF_ANKLE_BOUND * ankle_bound_ns(push_geometry(robot, PUSH_DIRECTIONS[plane]), PUSH_S)
        push = Push(impulse_ns / PUSH_S, PUSH_S, STAND_S, mpc.pendulum.com(nominal)[1])
        run = TemplateSimulator(mpc.pendulum, limits).run(
            lambda t, q, dq: mpc.control(q, dq), nominal, push, STAND_S + PUSH_S + RECOVER_S, CONTROL_PERIOD_S
        )
        if run.fell:
            raise RuntimeError(f"the recorded {plane} run fell ({run.reason}): lower the push")
        per_plane[plane] = list(zip(run.q, run.dq))
    return [dict(zip(PLANES, states)) for states in zip(*per_plane.values())]


def replay(
    robot, strategy: str, horizon_s: float, backend: str, states, configuration: str = "standing"
) -> tuple[np.ndarray, int]:
    """Wall time (s) of each ``BalanceMPC.solve`` of a fresh MPC (options :data:`CONFIGURATIONS` ``[configuration]``)
    fed ``states`` in order, and how many of its plans failed (the solver did not converge)."""
    options = {"horizon_s": horizon_s, "backend": backend, **CONFIGURATIONS[configuration]}
    mpc = BalanceMPC.for_robot(robot, strategy, **options)
    times = np.empty(len(states))
    failed = 0
    for index, state in enumerate(states):
        start = time.perf_counter()
        plan = mpc.solve(state)
        times[index] = time.perf_counter() - start
        failed += plan.status == PlanStatus.FAILED
    return times, failed


def probe_workload(iterations: int) -> float:
    """A fixed amount of plain Python arithmetic: its time varies only with the machine's load."""
    total = 0.0
    for index in range(iterations):
        total += index * 0.5
    return total


def calibrated_probe(target_s: float) -> int:
    """Iterations of :func:`probe_workload` that take about ``target_s`` on this machine."""
    iterations = 1000
    start = time.perf_counter()
    probe_workload(iterations)
    return max(1, int(iterations * target_s / (time.perf_counter() - start)))


def time_probe(iterations: int, calls: int) -> np.ndarray:
    times = np.empty(calls)
    for index in range(calls):
        start = time.perf_counter()
        probe_workload(iterations)
        times[index] = time.perf_counter() - start
    return times


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default="talos")
    parser.add_argument("--strategies", nargs="+", default=["full", "hip", "ankle"], choices=["full", "hip", "ankle"])
    parser.add_argument("--horizons", nargs="+", type=float, default=[0.5, 1.0, 1.5], help="horizons (s)")
    parser.add_argument("--backends", nargs="+", default=list(BACKENDS), choices=list(BACKENDS))
    parser.add_argument("--repeats", type=int, default=5, help="replays of the recorded run per measurement")
    parser.add_argument("--osqp-repeats", type=int, default=1, help="replays for osqp (~100x slower)")
    parser.add_argument("--mpc", choices=list(CONFIGURATIONS), default="standing",
                        help="the MPC's configuration (dipmpc.mpc.CONFIGURATIONS; the target is the standing one's)")
    parser.add_argument("--json", type=Path, help="write one row per measurement to this JSON file")
    args = parser.parse_args(argv)
    robot = dipmpc.load_robot(args.robot)
    states = recorded_states(robot)
    configurations = [args.mpc] if args.mpc == "standing" else [args.mpc, "standing"]
    cells = [(c, s, h, b) for c in configurations for s in args.strategies for h in args.horizons for b in args.backends
             if b in CONFIGURATION_BACKENDS.get(c, BACKENDS)]  # fmt: skip
    times = {cell: [] for cell in cells}
    failures = {cell: 0 for cell in cells}
    # The machine's own tail: a fixed workload as long as a typical tick, timed between the replays.
    probe_iterations = calibrated_probe(500e-6)
    probe = []
    started = time.perf_counter()
    # qpsolvers warns that osqp converts the dense matrices; osqp warns when it stops early (a failed plan).
    warnings.filterwarnings("ignore", module="qpsolvers")
    warnings.filterwarnings("ignore", module="osqp")
    for repeat in range(args.repeats):
        for configuration, strategy, horizon_s, backend in cells:
            if backend == "osqp" and repeat >= args.osqp_repeats:
                continue
            replay_times, failed = replay(robot, strategy, horizon_s, BACKENDS[backend], states, configuration)
            times[configuration, strategy, horizon_s, backend].append(replay_times)
            failures[configuration, strategy, horizon_s, backend] += failed
            probe.append(time_probe(probe_iterations, len(states) // 10))
        print(f"replay {repeat + 1}/{args.repeats} done ({time.perf_counter() - started:.0f} s)", file=sys.stderr)
    rows = []
    for configuration, strategy, horizon_s, backend in cells:
        replays = times[configuration, strategy, horizon_s, backend]
        calls_us = np.concatenate([r[1:] for r in replays]) * 1e6
        per_replay = [float(np.median(r[1:]) * 1e6) for r in replays]
        rows.append({
            "robot": robot.name, "mpc": configuration, "backend": backend, "strategy": strategy,
            "plane_strategies": plane_strategies(strategy), "horizon_s": horizon_s,
            "median_us": float(np.median(calls_us)), "p99_us": float(np.percentile(calls_us, 99)),
            "replay_median_spread_us": [min(per_replay), max(per_replay)], "replay_medians_us": per_replay,
            "calls": int(calls_us.size),
            "first_call_us": float(np.median([r[0] for r in replays]) * 1e6),
            "blas_threads": os.environ["OPENBLAS_NUM_THREADS"],
            "failed_fraction": failures[configuration, strategy, horizon_s, backend] / (len(replays) * len(states)),
        })  # fmt: skip
    for configuration in configurations:
        print(f"\nMPC configuration: {configuration} {CONFIGURATIONS[configuration]}")
        print_table([r for r in rows if r["mpc"] == configuration], len(states))
    if len(configurations) > 1:
        print_ratios(rows, *configurations)
    probe_us = np.concatenate(probe) * 1e6
    print(f"\nmachine load: a fixed {np.median(probe_us):.0f} µs workload timed between the replays has p99 "
          f"{np.percentile(probe_us, 99):.0f} µs and max {probe_us.max():.0f} µs (load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']})")
    target = next((r for r in rows if r["mpc"] == args.mpc and all(r[k] == v for k, v in TARGET.items())), None)
    if target is not None and args.mpc in TARGET_MEDIAN_US:
        limit = TARGET_MEDIAN_US[args.mpc]
        holds = target["median_us"] <= limit
        target["target_median_us"] = limit
        print(f"\ntarget ({args.mpc}: full, both planes, 1 s horizon, proxsuite warm, median <= {limit:.0f} µs): "
              f"{target['median_us']:.0f} µs, {'holds' if holds else 'MISSED by ' + format(target['median_us'] / limit, '.2f') + 'x'}")  # fmt: skip
    if args.json:
        write_json_atomic(args.json, rows)
        print(f"wrote {args.json}")
    return 0


def print_ratios(rows, configuration: str, yardstick: str) -> None:
    """Each measurement's median over the yardstick configuration's, the same strategy, horizon and back-end, and the
    range of the ratio replay by replay (the two took turns, so each pair shared the machine's load)."""
    print(f"\n{configuration} over {yardstick} (medians of the replays taking turns)")
    print(f"{'strategy':<8} {'horizon':>7} {'backend':<15} {'ratio':>6} {'replay by replay':>16}")
    by_cell = {(r["mpc"], r["strategy"], r["horizon_s"], r["backend"]): r for r in rows}
    for row in rows:
        if row["mpc"] != configuration:
            continue
        other = by_cell.get((yardstick, row["strategy"], row["horizon_s"], row["backend"]))
        if other is None:
            continue
        ratio = row["median_us"] / other["median_us"]
        pairs = [a / b for a, b in zip(row["replay_medians_us"], other["replay_medians_us"])]
        row[f"over_{yardstick}"] = ratio
        row[f"over_{yardstick}_per_replay"] = pairs
        print(f"{row['strategy']:<8} {row['horizon_s']:>6.1f}s {row['backend']:<15} {ratio:>6.2f} "
              f"{min(pairs):>5.2f}-{max(pairs):<5.2f}")


def print_table(rows, ticks: int) -> None:
    print(f"\nBalanceMPC.solve, both planes, per tick ({ticks} ticks of a pushed run per replay; 'first' is a"
          " replay's first call, left out of the median and p99; 'failed' the ticks whose solver did not converge), µs")
    print(f"{'strategy':<8} {'horizon':>7} {'backend':<15} {'median':>8} {'p99':>8} {'replay medians':>15} "
          f"{'calls':>6} {'x warm':>7} {'first':>7} {'failed':>7}")  # fmt: skip
    warm = {(r["strategy"], r["horizon_s"]): r["median_us"] for r in rows if r["backend"] == "proxsuite-warm"}
    for row in rows:
        spread = "{:.0f}-{:.0f}".format(*row["replay_median_spread_us"])
        reference = warm.get((row["strategy"], row["horizon_s"]))
        ratio = f"{row['median_us'] / reference:.1f}" if reference else ""
        print(f"{row['strategy']:<8} {row['horizon_s']:>6.1f}s {row['backend']:<15} {row['median_us']:>8.0f} "
              f"{row['p99_us']:>8.0f} {spread:>15} {row['calls']:>6} {ratio:>7} {row['first_call_us']:>7.0f} "
              f"{row['failed_fraction']:>6.0%}")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
