"""The ``dipmpc`` command line. Each sub-command is a ``_command_<name>`` function registered in :data:`COMMANDS`."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Callable

import numpy as np

from .errors import DipmpcError
from .signals import EXIT_INTERRUPTED, EXIT_TERMINATED, sigterm_as_interrupt


def _add_robots(subparsers) -> None:
    parser = subparsers.add_parser("robots", help="list the configured robots with their masses")
    parser.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    parser.set_defaults(run=_command_robots)


def _command_robots(args) -> int:
    from . import available_robots, load_robot

    rows = []
    for name in available_robots():
        robot = load_robot(name)
        rows.append({
            "name": name,
            "description": robot.config.description,
            "mass_kg": robot.total_mass_kg,
            "lower_mass_kg": robot.lower_mass_kg,
            "upper_mass_kg": robot.upper_mass_kg,
            "nv": robot.model.nv,
        })  # fmt: skip
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'robot':<8} {'mass kg':>8} {'lower kg':>9} {'upper kg':>9} {'dofs':>5}  description")
    for row in rows:
        print(
            f"{row['name']:<8} {row['mass_kg']:>8.2f} {row['lower_mass_kg']:>9.2f} {row['upper_mass_kg']:>9.2f} "
            f"{row['nv'] - 6:>5}  {row['description']}"
        )
    return 0


def _add_pendulum(subparsers) -> None:
    parser = subparsers.add_parser(
        "pendulum", help="map a robot posture onto the reconfigurable double inverted pendulum"
    )
    parser.add_argument("robot", help="configured robot name, robot config (.toml) or URDF path")
    posture = parser.add_mutually_exclusive_group()
    posture.add_argument("--q", help="configuration: nq numbers separated by spaces or commas (Pinocchio order)")
    posture.add_argument(
        "--posture", help="'standing' (the default) or a posture of the robot's SRDF, e.g. 'half_sitting'"
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(run=_command_pendulum)


def _configuration(robot, q_text: str | None, posture: str | None) -> np.ndarray:
    if q_text is not None:
        try:
            q = np.array([float(x) for x in q_text.replace(",", " ").split()])
        except ValueError:
            raise DipmpcError(f"--q must be numbers separated by spaces or commas, got {q_text!r}") from None
        if q.size != robot.model.nq:
            raise DipmpcError(f"--q has {q.size} numbers but {robot.name} needs nq = {robot.model.nq}")
        return q
    if posture in (None, "standing"):
        return robot.q_standing
    references = robot.model.referenceConfigurations
    if posture not in references:
        names = ["standing", *(entry.key() for entry in references)]
        raise DipmpcError(f"{robot.name} has no posture {posture!r}; known postures: {', '.join(names)}")
    return np.array(references[posture])


def _command_pendulum(args) -> int:
    from . import load_robot

    robot = load_robot(args.robot)
    q = _configuration(robot, args.q, args.posture)
    summary = robot.summary(q)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{robot.name}: {summary['mass_kg']:.2f} kg")
    if robot.config.source.startswith("detected"):
        print(f"  {robot.config.description}")
    print(f"  m1 = {summary['m1_kg']:.3f} kg (lower body)   m2 = {summary['m2_kg']:.3f} kg (upper body)")
    print(f"  l1 = {summary['l1_m']:.4f} m (ankle -> hip)   l2 = {summary['l2_m']:.4f} m (hip -> head)")
    print(f"  ankle height {summary['ankle_height_m']:.4f} m, CoM error {summary['com_error_m']:.1e} m")
    print(f"  {'plane':<9} {'θ1 deg':>8} {'θ2 deg':>8} {'d1 m':>7} {'d2 m':>7} {'k1':>6} {'k2':>6} {'residual m':>11}")
    for plane in ("sagittal", "frontal"):
        s = summary[plane]
        print(
            f"  {plane:<9} {math.degrees(s['theta1_rad']):>8.3f} {math.degrees(s['theta2_rad']):>8.3f} "
            f"{s['d1_m']:>7.4f} {s['d2_m']:>7.4f} {s['k1']:>6.3f} {s['k2']:>6.3f} {s['residual_m']:>11.4f}"
        )
    return 0


def _add_analyze(subparsers) -> None:
    from .analysis import paper
    from .analysis import push as push_analysis
    from .controller import STRATEGIES

    parser = subparsers.add_parser(
        "analyze", help="the paper's reconfiguration indicators (Table 1, Fig. 4-7) on a DeepMimic mocap clip or, "
                        "with --push, on a simulated push",
    )  # fmt: skip
    parser.add_argument(
        "clip", nargs="?", help="clip name (walk, run, or any humanoid3d_<name> of pybullet_data) or clip file"
    )
    parser.add_argument("--arms", choices=("free", "tied"), help="arms as recorded or held at neutral (default: both)")
    parser.add_argument("--plane", choices=("sagittal", "frontal"), default="sagittal",
                        help="plane of the rods (a push's is the one of its direction)")  # fmt: skip
    parser.add_argument("--body", choices=tuple(paper.BODY_LABELS), default=paper.DEFAULT_BODY,
                        help="masses of a clip's joint centres: de Leva's female or male segment table, or "
                             f"DeepMimic's own (default: {paper.DEFAULT_BODY}; {paper.REFERENCE_BODY} is shown "
                             "beside the others)")  # fmt: skip
    parser.add_argument("--out", help="also write the paper's figures 4-7 as PNG files into this folder")
    parser.add_argument("--json", action="store_true", help="print the result rows as JSON instead of a table")
    push = parser.add_argument_group("a simulated push instead of a clip (arms tied: locked by the controller)")
    push.add_argument("--push", metavar="ROBOT", help="push this robot once per arm condition, from standing")
    push.add_argument("--impulse", type=float, default=push_analysis.DEFAULT_IMPULSE_NS, metavar="J",
                      help=f"impulse of the push (N s, default: {push_analysis.DEFAULT_IMPULSE_NS:g})")  # fmt: skip
    push.add_argument("--direction", type=_push_direction, default=push_analysis.DEFAULT_DIRECTION,
                      help="forward, backward, left, right or degrees from +x toward +y; sets the plane "
                           f"(default: {push_analysis.DEFAULT_DIRECTION})")  # fmt: skip
    push.add_argument("--strategy", choices=STRATEGIES, default=push_analysis.DEFAULT_STRATEGY,
                      help=f"balance controller (default: {push_analysis.DEFAULT_STRATEGY})")  # fmt: skip
    parser.set_defaults(run=_command_analyze)


def _command_analyze(args) -> int:
    from .analysis import paper

    if args.clip is not None and args.push is not None:
        raise DipmpcError(f"give a clip or --push ROBOT, not both (got {args.clip!r} and --push {args.push})")
    if args.clip is None and args.push is None:
        raise DipmpcError("give a clip (walk, run, ... or a clip file) or --push ROBOT")
    if args.push is not None:
        return _analyze_push(args)
    motions, rows = paper.analyse_bodies(paper.conditions_for(args.clip, args.arms), args.plane, args.body)
    paths = []
    if args.out:
        from .analysis.figures import write_figures_by_body

        natural = next((paper.movement_label(r["motion"], r["arms"]) for r in rows if r["arms"] == "free"), None)
        paths = write_figures_by_body(motions, args.out, lean_and_k=natural)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(paper.format_report(rows))
    for path in paths:
        print(f"wrote {path}")
    return 0


def _analyze_push(args) -> int:
    """``dipmpc analyze --push ROBOT``: the indicators of one push per arm condition (the plane is the push's)."""
    from . import load_robot
    from .analysis.push import PUSH_ARMS, analyse_push, format_push_table, push_label

    motions, rows = analyse_push(load_robot(args.push), args.strategy, args.impulse, args.direction,
                                 PUSH_ARMS if args.arms is None else (args.arms,))  # fmt: skip
    paths = []
    if args.out:
        from .analysis.figures import write_figures

        paths = write_figures(motions, args.out, lean_and_k=push_label("free") if args.arms != "tied" else None)
    print(json.dumps(rows, indent=2) if args.json else format_push_table(rows))
    for path in paths:
        print(f"wrote {path}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _add_reach(subparsers) -> None:
    parser = subparsers.add_parser(
        "reach", help="measure with whole-body IK sweeps the pendulum ranges a robot can hold (k1, k2, leans)"
    )
    parser.add_argument("robot", help="configured robot name, robot config (.toml) or URDF path")
    parser.add_argument("--write", action="store_true", help="write the ranges into the robot's configuration")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(run=_command_reach)


def _command_reach(args) -> int:
    from pathlib import Path

    from . import load_robot
    from .reach import format_report, measure_reach, write_reach

    robot = load_robot(args.robot)
    source = Path(robot.config.source)
    if args.write and source.suffix != ".toml":
        raise DipmpcError(
            f"--write needs a robot configuration file, but {robot.name} was {robot.config.source}; "
            "write one (see robots/talos.toml) and pass its path"
        )
    report = measure_reach(robot)
    print(json.dumps(report.as_dict(), indent=2) if args.json else format_report(report))
    if args.write:
        write_reach(source, report)
        print(f"wrote the [reach.*] tables of {source}", file=sys.stderr if args.json else sys.stdout)
    return 0


def _add_viz(subparsers) -> None:
    parser = subparsers.add_parser(
        "viz", help="show a robot and its pendulum in meshcat: live on localhost, or written into an HTML file"
    )
    parser.add_argument("robot", help="configured robot name, robot config (.toml) or URDF path")
    parser.add_argument("--posture", help="'standing' (the default) or a posture of the robot's SRDF")
    parser.add_argument(
        "--sway", type=float, metavar="DEG",
        help="play a prescribed ankle sway of DEG degrees from standing, after a push arrow (kinematics only)",
    )  # fmt: skip
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--seconds", type=float, help="serve the live viewer for this long instead of until Ctrl-C")
    output.add_argument("--html", metavar="FILE", help="write a self-contained HTML file instead of serving")
    parser.set_defaults(run=_command_viz)


def _command_viz(args) -> int:
    from . import load_robot
    from .viz.command import run_viz

    robot = load_robot(args.robot)
    q = _configuration(robot, None, args.posture)
    return run_viz(robot, q, sway_deg=args.sway, seconds=args.seconds, html=args.html)


def _push_direction(text: str) -> str:
    from .push import direction_degrees

    try:
        direction_degrees(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return text


# A robot whose standing posture alone takes this share of a joint's torque limit is said to saturate.
STANDING_TORQUE_WARNING = 0.8


def _add_actuation(parser) -> None:
    from .controller import ACTUATIONS

    parser.add_argument(
        "--actuation", choices=ACTUATIONS,
        help="torque (the whole-body inverse dynamics) or position (IK and joint impedance); default: torque for a "
             "robot whose every joint has a torque limit, else position",
    )  # fmt: skip


def _add_push(subparsers) -> None:
    from .controller import STRATEGIES
    from .push import DEFAULT_OBSERVE_S, DEFAULT_PUSH_DURATION_S, DEFAULT_SETTLE_S

    parser = subparsers.add_parser(
        "push", help="push a simulated robot once under a balance controller and report how it recovered"
    )
    parser.add_argument("robot", help="configured robot name, robot config (.toml) or URDF path")
    size = parser.add_mutually_exclusive_group(required=True)
    size.add_argument("--impulse", type=float, metavar="J", help="impulse of the push (N s), over --duration")
    size.add_argument("--force", type=float, metavar="N",
                      help="a steady force (N) held for the whole observation window (--observe) instead")  # fmt: skip
    parser.add_argument(
        "--direction", type=_push_direction, default="forward",
        help="forward, backward, left, right, or degrees from +x toward +y (default: forward)",
    )  # fmt: skip
    parser.add_argument("--strategy", choices=STRATEGIES, default="full", help="balance controller (default: full)")
    parser.add_argument("--arms-tied", action="store_true", help="lock the arms to the trunk")
    _add_actuation(parser)
    parser.add_argument("--duration", type=float, default=DEFAULT_PUSH_DURATION_S, help="push duration (s)")
    parser.add_argument("--settle", type=float, default=DEFAULT_SETTLE_S, help="standing before the push (s)")
    parser.add_argument("--observe", type=float, default=DEFAULT_OBSERVE_S, help="watching after the push (s)")
    parser.add_argument("--plot", metavar="FILE", help="also plot CoM, CoP, leans, k and the push into a PNG")
    parser.add_argument("--html", metavar="FILE", help="also record the trial into a self-contained HTML file")
    parser.add_argument("--viz", action="store_true", help="show it live in meshcat on localhost (prints its URL)")
    parser.add_argument(
        "--viz-wait", type=float, default=0.0, metavar="SECONDS",
        help="with --viz, keep serving this long after the trial, replaying it (default: 0)",
    )  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(run=_command_push)


def _command_push(args) -> int:
    from . import load_robot
    from .push import push_command

    if not (math.isfinite(args.viz_wait) and args.viz_wait >= 0.0):
        raise DipmpcError(f"--viz-wait must be a non-negative number of seconds, got {args.viz_wait:g}")
    if args.viz_wait and not args.viz:
        raise DipmpcError("--viz-wait needs --viz")
    impulse_ns, duration_s, observe_s = args.impulse, args.duration, args.observe
    if args.force is not None:
        if not (math.isfinite(args.force) and args.force >= 0.0):
            raise DipmpcError(f"--force must be a non-negative force in N, got {args.force:g}")
        if not (math.isfinite(args.observe) and args.observe > 0.0):
            raise DipmpcError(f"--force holds the force for the observation window: --observe must be > 0 s, "
                              f"got {args.observe:g}")  # fmt: skip
        impulse_ns, duration_s, observe_s = args.force * args.observe, args.observe, 0.0
    robot = load_robot(args.robot)
    share, joint = robot.standing_torque_share()
    if share >= STANDING_TORQUE_WARNING:
        print(f"{robot.name}: standing alone takes {share:.2f} of the torque limit of {joint}: small pushes "
              "saturate its torques", file=sys.stderr if args.json else sys.stdout)  # fmt: skip
    try:
        return push_command(
            robot, args.strategy, impulse_ns, args.direction, duration_s, args.arms_tied,
            settle_s=args.settle, observe_s=observe_s, as_json=args.json, plot_path=args.plot, html_path=args.html,
            viz=args.viz, viz_wait_s=args.viz_wait, actuation=args.actuation,
        )  # fmt: skip
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return 130


def _add_demo(subparsers) -> None:
    from .demo import DEMO_DIRECTION, DEMO_IMPULSE_NS, DEMO_ROBOT

    parser = subparsers.add_parser(
        "demo", help="the whole pipeline on defaults: push TALOS in MuJoCo under the naive pd and under full"
    )
    parser.add_argument(
        "--robot", default=DEMO_ROBOT,
        help=f"configured robot name, robot config or URDF (default: {DEMO_ROBOT}, for which the push is chosen)",
    )  # fmt: skip
    parser.add_argument(
        "--impulse", type=float, default=DEMO_IMPULSE_NS, metavar="J",
        help=f"impulse of the push (N s; default: {DEMO_IMPULSE_NS:g}, which pd does not recover from and full does)",
    )  # fmt: skip
    parser.add_argument(
        "--direction", type=_push_direction, default=DEMO_DIRECTION,
        help=f"forward, backward, left, right, or degrees from +x toward +y (default: {DEMO_DIRECTION})",
    )  # fmt: skip
    _add_actuation(parser)
    parser.add_argument("--out", default="results/demo", metavar="DIR", help="where the plot and the recordings go")
    parser.set_defaults(run=_command_demo)


def _command_demo(args) -> int:
    from . import load_robot
    from .demo import run_demo

    try:
        run_demo(load_robot(args.robot), args.impulse, args.direction, args.out, actuation=args.actuation)
    except KeyboardInterrupt:
        print("\ninterrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


def _add_bench(subparsers) -> None:
    from .bench.push_recovery import (
        DEFAULT_DIRECTIONS, DEFAULT_OUT_DIR, DEFAULT_RESOLUTION_NS, DEFAULT_ROBOTS, STRATEGY_CELLS,
    )  # fmt: skip
    from .push import DEFAULT_OBSERVE_S, DEFAULT_PUSH_DURATION_S, DEFAULT_SETTLE_S

    parser = subparsers.add_parser("bench", help="benchmarks of the controller in simulation")
    benchmarks = parser.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    push = benchmarks.add_parser(
        "push", help="J_max per robot, direction and strategy by bisection, beside the analytic bounds"
    )
    push.add_argument("--robots", nargs="+", default=list(DEFAULT_ROBOTS), metavar="ROBOT", help="robot names or files")
    push.add_argument(
        "--directions", nargs="+", type=_push_direction, default=list(DEFAULT_DIRECTIONS), metavar="DIRECTION",
        help="forward, backward, left, right, or degrees from +x toward +y",
    )  # fmt: skip
    push.add_argument("--strategies", nargs="+", choices=list(STRATEGY_CELLS), default=list(STRATEGY_CELLS),
                      metavar="STRATEGY", help=f"some of {', '.join(STRATEGY_CELLS)} (default: all)")  # fmt: skip
    _add_actuation(push)
    push.add_argument("--planning", choices=("inline", "background"), default="inline",
                      help="where each trial's controller runs its MPC: within the tick (default) or in a worker "
                           "process beside it, its plans taken a few ticks late, as in a robot loop")  # fmt: skip
    push.add_argument("--plan-latency", type=int, metavar="TICKS",
                      help="with --planning background: how many ticks after its state a plan is taken (default: the "
                           "controller's, 3)")  # fmt: skip
    push.add_argument("--durations", "--duration", nargs="+", type=float, default=[DEFAULT_PUSH_DURATION_S],
                      metavar="S", help=f"push durations (s), a table each (default: {DEFAULT_PUSH_DURATION_S:g}); "
                      "with several, each goes into a folder of --out named after it, e.g. 1s")  # fmt: skip
    push.add_argument("--resolution", type=float, default=DEFAULT_RESOLUTION_NS, help="bisection resolution (N s)")
    push.add_argument("--settle", type=float, default=DEFAULT_SETTLE_S, help="standing before the push (s)")
    push.add_argument("--observe", type=float, default=DEFAULT_OBSERVE_S, help="watching after the push (s)")
    push.add_argument("--workers", type=int, help="local worker processes (default: one per CPU)")
    push.add_argument("--scheduler", metavar="ADDRESS", help="run the trials on this Dask scheduler's cluster")
    push.add_argument("--out", default=DEFAULT_OUT_DIR, metavar="DIR",
                      help=f"results and trial journal; rerun to resume (default: {DEFAULT_OUT_DIR})")  # fmt: skip
    push.set_defaults(run=_command_bench_push)


def _command_bench_push(args) -> int:
    from pathlib import Path

    from .bench.push_recovery import run_push_benchmark

    for duration_s in args.durations:
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise DipmpcError(f"--durations must be positive durations in seconds, got {duration_s:g}")
    if len(set(args.durations)) != len(args.durations):
        raise DipmpcError(f"--durations repeats a duration: {' '.join(f'{d:g}' for d in args.durations)}")
    for duration_s in args.durations:
        out_dir = args.out if len(args.durations) == 1 else str(Path(args.out, f"{duration_s:g}s"))
        try:
            results = run_push_benchmark(
                args.robots, args.directions, args.strategies, duration_s, out_dir, workers=args.workers,
                scheduler=args.scheduler, resolution_ns=args.resolution, settle_s=args.settle,
                observe_s=args.observe, actuation=args.actuation, planning=args.planning,
                plan_latency_ticks=args.plan_latency,
            )  # fmt: skip
        except KeyboardInterrupt:
            print(f"\ninterrupted: the finished trials are journaled in {out_dir}; rerun the same command to "
                  "resume", file=sys.stderr)  # fmt: skip
            return 130
        print(f"pushes of {duration_s:g} s:")
        print(Path(out_dir, "results.md").read_text())
        timing = results["timing"]
        print(f"{timing['trials_run']} trials run and {timing['trials_journaled']} taken from the journal on "
              f"{timing['where']} in {timing['wall_time_s']:.0f} s; wrote results.json, results.md and j_max.png "
              f"into {out_dir}")  # fmt: skip
    return 0


COMMANDS: list[Callable] = [_add_demo, _add_robots, _add_pendulum, _add_analyze, _add_reach, _add_viz, _add_push, _add_bench]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dipmpc", description="Balance control of humanoids with the reconfigurable double inverted pendulum."
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMANDS:
        add(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv``; its exit status. ``kill`` (SIGTERM) stops a command as Ctrl-C does (its processes
    end, its files stay consistent), and then its status is 143, whatever it returned."""
    args = build_parser().parse_args(argv)
    with sigterm_as_interrupt() as termination:
        try:
            status = args.run(args)
        except DipmpcError as error:
            print(f"dipmpc {args.command}: error: {error}", file=sys.stderr)
            status = 2
        except KeyboardInterrupt:  # from a command with nothing of its own to say
            print("\ninterrupted", file=sys.stderr)
            status = EXIT_INTERRUPTED
    return EXIT_TERMINATED if termination.received else status


if __name__ == "__main__":
    sys.exit(main())
