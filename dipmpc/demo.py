"""``dipmpc demo``: one push, two controllers. The naive joint PD falls where the reconfigurable pendulum recovers.

The robot (TALOS by default) is pushed at its torso by the benchmark protocol of ``docs/protocol.md`` (1 s standing,
a 0.1 s push, 4 s to recover), once under ``pd`` (the stiff joint impedance holding the standing posture) and once
under ``full`` (the balance MPC with leans and mass shifts, realised by the whole-body layer). The default push lies
between the two controllers' J_max on TALOS under torque actuation, backward: ``pd`` recovers up to about 24 N·s,
``full`` up to about 34. The demo prints a few lines on each trial, plots the two side by side and records each
into an HTML file that replays it offline.

Before the timed trials a short pushed warm-up loads every compiled kernel of the controllers. On a machine's first
run Numba compiles them then (a minute or more on two cores; :mod:`dipmpc.jit` caches the machine code on disk for
later runs), and the demo says so; the trials' speed excludes it.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from .bounds import direction_plane
from .humanoid import Humanoid
from .push import PLOT_LOG_PERIOD_S, PushResult, PushTick, run_push

DEMO_ROBOT = "talos"
# Between pd's and full's J_max on TALOS pushed backward at the torso under torque actuation (about 24 and 34 N·s).
DEMO_IMPULSE_NS = 31.0
DEMO_DIRECTION = "backward"
DEMO_STRATEGIES = ("pd", "full")
# A warm-up still running after this long is compiling the kernels rather than loading them: say so.
COMPILE_NOTICE_AFTER_S = 3.0
# The warm-up's push: long and strong enough for the observer to see it, so that the pushed paths compile too.
WARM_UP_PUSH_NS, WARM_UP_PUSH_S = 6.0, 0.02


@dataclass(frozen=True)
class DemoRun:
    """What :func:`run_demo` did: the trials, the files it wrote and where the time went (s)."""

    results: tuple[PushResult, ...]
    written: tuple[Path, ...]
    warm_up_s: float
    compiled: bool


def warm_up(
    robot: Humanoid, strategies, actuation: str | None = None, notes: TextIO = sys.stdout
) -> tuple[float, bool]:
    """Run each strategy through a short pushed trial, so that every compiled kernel is loaded before the timed
    trials; on a machine's first run this compiles them, and a notice says so once it has taken a few seconds.

    Returns the warm-up's wall time (s) and whether the notice was given (it was compiling)."""
    noticed = threading.Event()

    def notice() -> None:
        noticed.set()
        print("compiling the controller's kernels with Numba: only the first run on this machine, a minute or more "
              "on two cores; they are cached on disk for later runs ...", file=notes, flush=True)  # fmt: skip

    timer = threading.Timer(COMPILE_NOTICE_AFTER_S, notice)
    timer.daemon = True
    start = time.perf_counter()
    timer.start()
    try:
        for strategy in strategies:
            run_push(robot, strategy, WARM_UP_PUSH_NS, DEMO_DIRECTION, WARM_UP_PUSH_S, settle_s=0.03, observe_s=0.03,
                     actuation=actuation)  # fmt: skip
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - start
    if noticed.is_set():
        print(f"compiled in {elapsed:.0f} s", file=notes, flush=True)
    return elapsed, noticed.is_set()


def _trial_line(result: PushResult) -> str:
    """Two lines on a trial: its verdict, then how far the body moved and how the pendulum reconfigured."""
    verdict = "recovered" if result.survived else f"FAILED, {result.failure}"
    (k1_low, k1_high), (k2_low, k2_high) = result.k1_range, result.k2_range
    return (f"  {result.strategy:<5} {verdict}\n"
            f"        CoM moved {result.max_com_displacement_m * 1e3:.0f} mm, "
            f"hip angle {result.max_hip_angle_deg:.1f}°, "
            f"k1 {k1_low:.3f}..{k1_high:.3f}, k2 {k2_low:.3f}..{k2_high:.3f}")  # fmt: skip


def run_demo(
    robot: Humanoid,
    impulse_ns: float = DEMO_IMPULSE_NS,
    direction: str | float = DEMO_DIRECTION,
    out_dir: str | Path = "results/demo",
    *,
    strategies=DEMO_STRATEGIES,
    actuation: str | None = None,
    settle_s: float | None = None,
    observe_s: float | None = None,
    notes: TextIO = sys.stdout,
) -> DemoRun:
    """Push ``robot`` once under each of ``strategies``, print a few lines on each, and write ``push.png`` (the
    trials side by side) and ``<strategy>.html`` (each trial replayed in meshcat, offline) into ``out_dir``.

    ``settle_s`` and ``observe_s`` shorten the protocol (``docs/protocol.md``'s 1 s and 4 s by default)."""
    from tqdm import tqdm

    from .viz import Push, Recorder, plot_push_comparison

    protocol = {name: value for name, value in (("settle_s", settle_s), ("observe_s", observe_s)) if value is not None}
    plane, _ = direction_plane(direction)
    out = Path(out_dir)
    standing = robot.pendulum_state(robot.q_standing).plane(plane)
    print(f"{robot.name}: {robot.total_mass_kg:.1f} kg as a pendulum of a {robot.lower_mass_kg:.1f} kg lower and a "
          f"{robot.upper_mass_kg:.1f} kg upper body, standing at k1 = {standing.k1:.3f}, k2 = {standing.k2:.3f}",
          file=notes)  # fmt: skip
    warm_up_s, compiled = warm_up(robot, strategies, actuation, notes)

    results, recorders, written = [], [], []
    for strategy in strategies:
        recorder = Recorder(robot, title=f"dipmpc demo {robot.name}: {strategy}, {impulse_ns:g} N s {direction}")
        recorders.append(recorder)
        with tqdm(total=None, unit="s", desc=f"{strategy}", file=sys.stderr, leave=False,
                  bar_format="{desc}: {n:.2f} s simulated [{elapsed}]") as bar:  # fmt: skip

            def on_tick(tick: PushTick, recorder=recorder, bar=bar) -> None:
                pushing = bool(tick.push_force_n.any())
                recorder.add(tick.time_s, tick.q, tick.v, cop_m=tick.cop_m, pendulum=tick.pendulum,
                             push=Push(tick.push_point_m, tick.push_force_n) if pushing else None)  # fmt: skip
                if tick.time_s - bar.n >= 0.1:
                    bar.update(tick.time_s - bar.n)

            results.append(run_push(robot, strategy, impulse_ns, direction, actuation=actuation,
                                    log_period_s=PLOT_LOG_PERIOD_S, on_tick=on_tick, **protocol))  # fmt: skip

    first = results[0]
    print(f"{robot.name} pushed {direction} on {first.push_body} ({first.push_height_m:.2f} m high) with "
          f"{impulse_ns:g} N·s in {first.duration_s:g} s, {first.actuation} actuation:", file=notes)  # fmt: skip
    for result in results:
        print(_trial_line(result), file=notes)
    simulated = sum(result.sim_time_s for result in results)
    wall = sum(result.wall_time_s for result in results)
    speed = simulated / wall if wall > 0 else math.inf
    compile_note = f"; compiling took {warm_up_s:.0f} s before, once" if compiled else ""
    print(f"simulated {simulated:.2f} s in {wall:.1f} s ({speed:.2f}x real time{compile_note})", file=notes)

    logs = [result.log for result in results]
    if all(log is not None for log in logs):
        labels = [f"{r.strategy}: {'recovered' if r.survived else 'failed'}" for r in results]
        title = f"{robot.name} pushed {direction} with {impulse_ns:g} N·s at the torso"
        written.append(plot_push_comparison(logs, labels, plane, out / "push.png", title))
    for strategy, recorder in zip(strategies, recorders):
        if recorder.frames:
            written.append(recorder.write_html(out / f"{strategy}.html"))
    print("wrote " + ", ".join(str(path) for path in written) + " (open the HTML files in a browser to replay)",
          file=notes)  # fmt: skip
    return DemoRun(tuple(results), tuple(written), warm_up_s, compiled)
