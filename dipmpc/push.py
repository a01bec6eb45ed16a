"""One push-recovery trial in simulation, following the benchmark protocol of ``docs/protocol.md``.

:func:`run_push` stands the robot in its standing posture on both feet, runs the balance controller for
``settle_s`` (1 s), pushes the torso horizontally with a rectangular force for ``duration_s`` (0.1 s) and keeps the
controller running for ``observe_s`` (4 s) after the push. The trial succeeds when the robot neither falls (the
simulation's fall detection: base height and tilt, no body but the feet on the ground) nor steps (no foot slides or
lifts off by more than the simulation's stepping tolerance, 5 mm, measured from where the feet were when the push
began). A trial stops as soon as it has failed.

The push acts at the CoM of the simulation's push body (the heaviest upper-body link, e.g. TALOS' ``torso_2_link``),
well above the robot's CoM; the analytic bounds of :mod:`dipmpc.bounds` assume a push at the CoM.

Trials are deterministic: each builds a new :class:`~dipmpc.controller.BalanceController` and resets the
simulation, so the same inputs give the same numbers however many trials ran before in the same process.

    result = run_push(load_robot("talos"), "pd", impulse_ns=20.0, direction="forward")
    result.survived, result.failure, result.max_com_displacement_m
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from .bounds import DIRECTIONS, direction_plane
from .controller import STRATEGIES, BalanceController, Command
from .humanoid import Humanoid
from .mapping import PendulumState
from .sim import Simulation

if TYPE_CHECKING:
    from .viz.plots import PushLog

DEFAULT_SETTLE_S = 1.0
DEFAULT_PUSH_DURATION_S = 0.1
DEFAULT_OBSERVE_S = 4.0
# Sample period of the log behind ``dipmpc push --plot``: fine enough for the CoP's excursions during a 0.1 s push.
PLOT_LOG_PERIOD_S = 0.005


def direction_degrees(direction: str | float) -> float:
    """A push direction in degrees from +x toward +y, in [0, 360): ``forward``, ``backward``, ``left``, ``right``,
    or an angle (a number, or a string holding one)."""
    if isinstance(direction, str):
        if direction in DIRECTIONS:
            return DIRECTIONS[direction]
        try:
            direction = float(direction)
        except ValueError:
            raise ValueError(
                f"unknown push direction {direction!r}: use {', '.join(DIRECTIONS)} or an angle in degrees "
                "from +x (forward) toward +y (left)"
            ) from None
    degrees = float(direction)
    if not math.isfinite(degrees):
        raise ValueError(f"the push direction must be a finite angle in degrees, got {direction!r}")
    return degrees % 360.0


def support_margin_m(polygon_m: np.ndarray, point_m: np.ndarray) -> float:
    """Distance (m) from ``point_m`` (x, y) to the edge of the convex counter-clockwise polygon ``polygon_m``
    (k x 2): positive inside, negative outside (there, the distance to the farthest edge line it is beyond)."""
    starts = polygon_m
    edges = np.roll(polygon_m, -1, axis=0) - starts
    offsets = point_m[:2] - starts
    # Left of a counter-clockwise edge is inside.
    inside = (edges[:, 0] * offsets[:, 1] - edges[:, 1] * offsets[:, 0]) / np.hypot(edges[:, 0], edges[:, 1])
    return float(inside.min())


@dataclass(frozen=True)
class PushTick:
    """What a trial's tick saw, handed to ``on_tick`` (SI units, world frame).

    Attributes:
        time_s: Simulated time at the start of the tick.
        q, v: Measured configuration and velocity (Pinocchio's conventions), what the controller was given.
        cop_m: Measured centre of pressure (x, y, 0) of the last simulation step; ``None`` with no foot loaded.
        push_force_n: Push force (3) acting during this tick's step; zero outside the push.
        push_point_m: World position (3) of the pushed point.
        pendulum: The pendulum state of ``q, v``.
        command: The controller's command of this tick.
    """

    time_s: float
    q: np.ndarray
    v: np.ndarray
    cop_m: np.ndarray | None
    push_force_n: np.ndarray
    push_point_m: np.ndarray
    pendulum: PendulumState
    command: Command


@dataclass(frozen=True)
class PushResult:
    """The outcome of one push trial (SI units; angles in degrees where named ``_deg``).

    Attributes:
        robot, strategy, arms_tied: Who was pushed, and under which controller.
        actuation: How the controller drove the joints: ``"torque"`` or ``"position"``.
        impulse_ns, direction_deg, duration_s: The push: impulse (N s), direction (degrees from +x toward +y) and
            duration (s); its force is ``impulse_ns / duration_s``.
        survived: No fall and no step.
        failure: Why not (``None`` when it survived), e.g. ``"fell at 1.63 s: base tilted 60 degrees"``.
        fell, stepped: The two ways to fail.
        push_body, push_height_m: The pushed body (its CoM is the pushed point) and that point's height when the
            push began (m).
        max_com_displacement_m: Largest horizontal distance of the CoM from where it was when the push began.
        min_cop_margin_m: Smallest distance of the measured CoP to the edge of the support polygon, from the push
            on (0: the CoP reached the edge; the polygon is the one of the feet when the push began); ``None`` when
            the trial failed before the push.
        max_hip_angle_deg: Largest change of the hip angle (θ2 - θ1, in the push's plane) from its value when the
            push began.
        k1_range, k2_range: ``(min, max)`` of the normalised mass positions in the push's plane over the run.
        max_torque_ratio: Largest ``|τ| / τ_max`` of any joint over the run (1: a joint saturated).
        max_foot_slide_m, max_foot_lift_m: Largest slide and lift-off of either foot since the push began.
        holding_ticks, controller_message: Ticks in which the controller did not balance normally (it held its last
            command: a failed or non-finite tick, or it judged the robot fallen) and the first reason it gave.
        sim_time_s: Simulated time (s), short of the full protocol when the trial stopped at a failure.
        wall_time_s: Wall time of the trial (s).
        log: Time series of the trial (``None`` unless ``log_period_s`` was given); see
            :class:`dipmpc.viz.PushLog`.
    """

    robot: str
    strategy: str
    arms_tied: bool
    actuation: str
    impulse_ns: float
    direction_deg: float
    duration_s: float
    survived: bool
    failure: str | None
    fell: bool
    stepped: bool
    push_body: str
    push_height_m: float
    max_com_displacement_m: float
    min_cop_margin_m: float | None
    max_hip_angle_deg: float
    k1_range: tuple[float, float]
    k2_range: tuple[float, float]
    max_torque_ratio: float
    max_foot_slide_m: float
    max_foot_lift_m: float
    holding_ticks: int
    controller_message: str
    sim_time_s: float
    wall_time_s: float
    log: "PushLog | None" = field(default=None, repr=False, compare=False)

    @property
    def force_n(self) -> float:
        """Magnitude of the push force (N)."""
        return self.impulse_ns / self.duration_s

    def as_dict(self) -> dict:
        """The result as JSON-ready values, without the log; with the push's force (N)."""
        values = {
            name: list(value) if isinstance(value, tuple) else value
            for name, value in self.__dict__.items()
            if name != "log"
        }
        values["force_n"] = self.force_n
        return values


class _Extremes:
    """Running extremes of the quantities a :class:`PushResult` reports."""

    def __init__(self, plane: str, effort_limits_nm: np.ndarray):
        self.plane = plane
        self.inverse_effort = 1.0 / effort_limits_nm
        self.k1 = [math.inf, -math.inf]
        self.k2 = [math.inf, -math.inf]
        self.min_cop_margin_m = math.inf
        self.max_torque_ratio = 0.0
        self.max_com_displacement_m = 0.0
        self.max_hip_change_rad = 0.0
        self.polygon_m: np.ndarray | None = None
        self.com_at_push_m: np.ndarray | None = None
        self.hip_at_push_rad = 0.0

    def start_push(self, state: PendulumState, polygon_m: np.ndarray) -> None:
        self.polygon_m = polygon_m
        self.com_at_push_m = state.com_m[:2].copy()
        self.hip_at_push_rad = state.plane(self.plane).hip_angle_rad

    def observe(self, state: PendulumState, cop_m: np.ndarray | None) -> None:
        planar = state.plane(self.plane)
        k1, k2 = planar.k1, planar.k2
        self.k1 = [min(self.k1[0], k1), max(self.k1[1], k1)]
        self.k2 = [min(self.k2[0], k2), max(self.k2[1], k2)]
        if cop_m is not None and self.polygon_m is not None:
            self.min_cop_margin_m = min(self.min_cop_margin_m, support_margin_m(self.polygon_m, cop_m))
        if self.com_at_push_m is not None:
            offset = state.com_m[:2] - self.com_at_push_m
            self.max_com_displacement_m = max(self.max_com_displacement_m, math.hypot(offset[0], offset[1]))
            self.max_hip_change_rad = max(self.max_hip_change_rad, abs(planar.hip_angle_rad - self.hip_at_push_rad))

    def observe_torques(self, torques_nm: np.ndarray) -> None:
        """Torques that acted in a step (N m); before the first step there are none to read."""
        self.max_torque_ratio = max(self.max_torque_ratio, float(np.max(np.abs(torques_nm) * self.inverse_effort)))


def run_push(
    robot: Humanoid,
    strategy: str,
    impulse_ns: float,
    direction: str | float,
    duration_s: float = DEFAULT_PUSH_DURATION_S,
    arms_tied: bool = False,
    *,
    settle_s: float = DEFAULT_SETTLE_S,
    observe_s: float = DEFAULT_OBSERVE_S,
    simulation: Simulation | None = None,
    controller_options: dict | None = None,
    actuation: str | None = None,
    log_period_s: float | None = None,
    on_tick: Callable[[PushTick], None] | None = None,
) -> PushResult:
    """Push ``robot`` once under a controller and say whether it recovered without stepping (``docs/protocol.md``).

    Args:
        robot: The humanoid.
        strategy: ``"full"``, ``"hip"``, ``"ankle"`` or ``"pd"`` (see :class:`~dipmpc.controller.BalanceController`).
        impulse_ns: Impulse of the push (N s, >= 0).
        direction: ``forward``, ``backward``, ``left``, ``right`` or degrees from +x toward +y.
        duration_s: Duration of the rectangular push (s).
        arms_tied: Lock the arms to the trunk.
        settle_s: Time the controller stands the robot before the push (s).
        observe_s: Time after the end of the push in which the robot must not fall or step (s).
        simulation: A :class:`~dipmpc.sim.Simulation` of ``robot`` to reuse (it is reset); a new one otherwise.
        controller_options: More keyword arguments of :class:`~dipmpc.controller.BalanceController` (gains,
            ``mpc_options``, ...); its tick is the simulation's time step.
        actuation: ``"torque"`` or ``"position"``; by default the robot's
            (:func:`~dipmpc.controller.default_actuation`).
        log_period_s: Record a :class:`dipmpc.viz.PushLog` with a sample every this many seconds (s) into
            :attr:`PushResult.log`; no log when ``None``.
        on_tick: Called every tick with a :class:`PushTick` (to record or show the trial as it runs).
    """
    start_wall = time.perf_counter()
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}: use one of {', '.join(STRATEGIES)}")
    if not (math.isfinite(impulse_ns) and impulse_ns >= 0.0):
        raise ValueError(f"impulse_ns must be a non-negative impulse in N s, got {impulse_ns!r}")
    for name, value in (("duration_s", duration_s), ("settle_s", settle_s), ("observe_s", observe_s)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a non-negative duration in seconds, got {value!r}")
    degrees = direction_degrees(direction)
    plane, _ = direction_plane(degrees)
    sim = Simulation(robot) if simulation is None else simulation
    if sim.robot is not robot:
        raise ValueError(f"the simulation is of {sim.robot.name}, not of {robot.name}: pass a Simulation(robot)")
    step_s = sim.timestep_s
    settle_steps = round(settle_s / step_s)
    push_steps = round(duration_s / step_s)
    if push_steps < 1:
        raise ValueError(f"duration_s = {duration_s} s is shorter than the simulation's time step ({step_s} s)")
    total_steps = settle_steps + push_steps + round(observe_s / step_s)
    radians = math.radians(degrees)
    # The simulation pushes for whole time steps: the force that gives the impulse over them.
    force_n = impulse_ns / (push_steps * step_s) * np.array([math.cos(radians), math.sin(radians), 0.0])

    # A new controller per trial: reset() does not restore everything (the MPC's warm start survives it), and a
    # trial must not depend on the trials that ran before it.
    controller = BalanceController(robot, strategy, arms_tied=arms_tied, tick_s=step_s, actuation=actuation,
                                   **(controller_options or {}))  # fmt: skip
    with controller:  # ends a background planner's worker with the trial
        return _run_trial(robot, strategy, impulse_ns, degrees, plane, duration_s, arms_tied, sim, controller,
                          settle_steps, push_steps, total_steps, force_n, log_period_s, on_tick, start_wall)


def _run_trial(robot, strategy, impulse_ns, degrees, plane, duration_s, arms_tied, sim, controller, settle_steps,
               push_steps, total_steps, force_n, log_period_s, on_tick, start_wall) -> PushResult:  # fmt: skip
    step_s = sim.timestep_s
    sim.reset()
    sim.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
    extremes = _Extremes(plane, sim.mujoco_humanoid.effort_limits_nm)
    samples = [] if log_period_s is not None else None
    log_every = max(1, round(log_period_s / step_s)) if log_period_s is not None else 0
    if samples is not None:
        from .viz.plots import PushSample  # plotting is optional: only logged trials need the viewer package

    no_force = np.zeros(3)
    cop_m = sim.cop_m()
    push_height_m = float(sim.push_point_m()[2])
    holding_ticks, controller_message = 0, ""
    failure = None
    steps_run = 0
    for step in range(total_steps):
        time_s = sim.time_s
        q, v = sim.q, sim.v
        command = controller.step(q, v)
        state = command.pendulum if command.pendulum is not None else robot.pendulum_state(q, v)
        if not command.status.ok:
            holding_ticks += 1
            if not controller_message:
                controller_message = f"{command.status.mode} at {time_s:.3f} s: {command.status.message}"
        if step == settle_steps:
            # The stepping criterion counts foot motion from here: the settling before the push is the
            # controller finding its stance, not a step.
            sim.anchor_feet()
            extremes.start_push(state, robot.support_polygon(q))
            push_height_m = float(sim.push_point_m()[2])
            sim.push(force_n, duration_s)
        pushing = sim.pushing
        extremes.observe(state, cop_m)
        if samples is not None and step % log_every == 0:
            samples.append(PushSample.from_robot(
                robot, time_s, q, np.full(2, np.nan) if cop_m is None else cop_m,
                force_n if pushing else no_force, pendulum=state,
            ))  # fmt: skip
        if on_tick is not None:
            on_tick(PushTick(time_s, q, v, cop_m, force_n if pushing else no_force, sim.push_point_m(), state,
                             command))  # fmt: skip
        sim.step(command.tau_ff, command.q_ref, command.v_ref)
        steps_run += 1
        extremes.observe_torques(sim.joint_torques_nm)
        cop_m = sim.cop_m()
        failure = _failure(sim, before_push=step < settle_steps)
        if failure is not None:
            break

    log = None
    if samples is not None and len(samples) >= 2:
        from .viz.plots import PushLog

        arms = ", arms tied" if arms_tied else ""
        log = PushLog.from_samples(samples, title=f"{robot.name}, {strategy}{arms}: {impulse_ns:g} N s push "
                                                  f"at {degrees:g} deg for {duration_s:g} s")  # fmt: skip
    return PushResult(
        robot=robot.name,
        strategy=strategy,
        arms_tied=bool(arms_tied),
        actuation=controller.actuation,
        impulse_ns=float(impulse_ns),
        direction_deg=degrees,
        duration_s=float(duration_s),
        survived=failure is None,
        failure=failure,
        fell=sim.fallen,
        stepped=sim.stepped,
        push_body=sim.push_point_body,
        push_height_m=push_height_m,
        max_com_displacement_m=extremes.max_com_displacement_m,
        min_cop_margin_m=extremes.min_cop_margin_m if math.isfinite(extremes.min_cop_margin_m) else None,
        max_hip_angle_deg=math.degrees(extremes.max_hip_change_rad),
        k1_range=tuple(extremes.k1),
        k2_range=tuple(extremes.k2),
        max_torque_ratio=extremes.max_torque_ratio,
        max_foot_slide_m=float(sim.foot_slide_m.max()),
        max_foot_lift_m=float(sim.foot_lift_m.max()),
        holding_ticks=holding_ticks,
        controller_message=controller_message,
        sim_time_s=steps_run * step_s,
        wall_time_s=time.perf_counter() - start_wall,
        log=log,
    )


def _failure(sim: Simulation, before_push: bool) -> str | None:
    """Why the trial has failed by now (``None`` if it has not): a fall, or a foot that slid or lifted off."""
    when = "before the push: " if before_push else ""
    if sim.fallen:
        return f"{when}fell at {sim.fall_time_s:.2f} s: {sim.fall_reason}"
    if sim.stepped:
        slide, lift = sim.foot_slide_m, sim.foot_lift_m
        foot = int(np.argmax(np.maximum(slide, lift)))
        motion = "slid" if slide[foot] >= lift[foot] else "lifted"
        distance_mm = max(slide[foot], lift[foot]) * 1e3
        side = ("left", "right")[foot]
        allowed_mm = sim.stepping_tolerance_m * 1e3
        return f"{when}stepped at {sim.time_s:.2f} s: {side} foot {motion} {distance_mm:.2f} mm (> {allowed_mm:g} mm)"
    return None


def format_result(result: PushResult, com_height_m: float | None = None) -> str:
    """A human-readable report of a trial."""
    arms = "arms tied" if result.arms_tied else "arms free"
    com = "" if com_height_m is None else f", CoM at {com_height_m:.3f} m"
    verdict = "survived" if result.survived else f"FAILED: {result.failure}"
    speed = result.sim_time_s / result.wall_time_s if result.wall_time_s > 0 else math.inf
    margin = "none: no push"
    if result.min_cop_margin_m is not None:
        margin = f"{result.min_cop_margin_m * 1e3:8.1f} mm to the support edge"
    lines = [
        f"{result.robot}, strategy {result.strategy} ({result.actuation} actuation), {arms}: "
        f"{result.impulse_ns:g} N s push at "
        f"{result.direction_deg:g} deg ({result.force_n:g} N for {result.duration_s:g} s) on {result.push_body} "
        f"({result.push_height_m:.3f} m high{com})",
        verdict,
        f"  max CoM displacement  {result.max_com_displacement_m * 1e3:8.1f} mm",
        f"  min CoP margin        {margin}",
        f"  max hip angle change  {result.max_hip_angle_deg:8.2f} deg",
        f"  k1 range              {result.k1_range[0]:.3f} .. {result.k1_range[1]:.3f}",
        f"  k2 range              {result.k2_range[0]:.3f} .. {result.k2_range[1]:.3f}",
        f"  max |torque| / limit  {result.max_torque_ratio:8.2f}",
        f"  foot slide, lift      {result.max_foot_slide_m * 1e3:.1f} mm, {result.max_foot_lift_m * 1e3:.1f} mm",
    ]
    if result.holding_ticks:
        lines.append(f"  controller held its command for {result.holding_ticks} ticks; first: "
                     f"{result.controller_message}")  # fmt: skip
    lines.append(f"  simulated {result.sim_time_s:.2f} s in {result.wall_time_s:.2f} s ({speed:.1f}x real time)")
    return "\n".join(lines)


def push_command(
    robot: Humanoid,
    strategy: str,
    impulse_ns: float,
    direction: str | float,
    duration_s: float = DEFAULT_PUSH_DURATION_S,
    arms_tied: bool = False,
    *,
    settle_s: float = DEFAULT_SETTLE_S,
    observe_s: float = DEFAULT_OBSERVE_S,
    as_json: bool = False,
    plot_path: str | None = None,
    html_path: str | None = None,
    viz: bool = False,
    viz_wait_s: float = 0.0,
    actuation: str | None = None,
) -> int:
    """``dipmpc push``: run one trial with a progress bar on stderr, print its result (a report, or JSON), and
    optionally plot it (:func:`dipmpc.viz.plot_push_log`), record it into an HTML file
    (:class:`dipmpc.viz.Recorder`) and show it live (``viz``: a meshcat server on localhost whose URL is printed,
    kept serving ``viz_wait_s`` seconds after the trial, replaying it; it ends with the command, also on an error
    or Ctrl-C)."""
    import contextlib
    import json
    import sys

    from tqdm import tqdm

    if not (math.isfinite(viz_wait_s) and viz_wait_s >= 0.0):
        raise ValueError(f"viz_wait_s must be a non-negative duration in seconds, got {viz_wait_s!r}")
    notes = sys.stderr if as_json else sys.stdout
    total_s = settle_s + duration_s + observe_s
    callbacks = []
    recorder = None
    if html_path is not None:
        from .viz import Push, Recorder

        arms = ", arms tied" if arms_tied else ""
        recorder = Recorder(robot, title=f"dipmpc push {robot.name}: {strategy}{arms}, {impulse_ns:g} N s")

        def record(tick: PushTick) -> None:
            pushing = bool(tick.push_force_n.any())
            recorder.add(tick.time_s, tick.q, tick.v, cop_m=tick.cop_m, pendulum=tick.pendulum,
                         push=Push(tick.push_point_m, tick.push_force_n) if pushing else None)  # fmt: skip

        callbacks.append(record)
    with contextlib.ExitStack() as cleanup:
        live = None
        if viz:
            live = cleanup.enter_context(_LiveView(robot))
            print(f"meshcat viewer of {robot.name}: {live.viewer.url}", file=notes, flush=True)
            callbacks.append(live.show)
        bar_format = "{l_bar}{bar}| {n:.2f}/{total:.2f} s simulated [{elapsed}<{remaining}]"
        with tqdm(total=round(total_s, 3), unit="s", desc=f"simulating {robot.name}", file=sys.stderr, leave=False,
                  bar_format=bar_format) as bar:  # fmt: skip
            update_every_s = 0.05

            def progress(tick: PushTick) -> None:
                if tick.time_s - bar.n >= update_every_s:
                    bar.update(tick.time_s - bar.n)

            callbacks.append(progress)

            def on_tick(tick: PushTick) -> None:
                for callback in callbacks:
                    callback(tick)

            result = run_push(
                robot, strategy, impulse_ns, direction, duration_s, arms_tied, settle_s=settle_s,
                observe_s=observe_s, log_period_s=PLOT_LOG_PERIOD_S if plot_path is not None else None,
                on_tick=on_tick, actuation=actuation,
            )  # fmt: skip
        written = []
        if plot_path is not None:
            from .viz import plot_push_log

            written.append(plot_push_log(result.log, plot_path))
        if recorder is not None:
            written.append(recorder.write_html(html_path))
        if as_json:
            print(json.dumps(result.as_dict(), indent=2))
        else:
            print(format_result(result, com_height_m=float(robot.com(robot.q_standing)[2])))
        for path in written:
            print(f"wrote {path}", file=notes)
        if live is not None and viz_wait_s > 0.0:
            try:  # a Ctrl-C right after the notice, too, only ends the replay
                print(f"replaying the trial in the viewer for {viz_wait_s:g} s (Ctrl-C stops)", file=notes, flush=True)
                live.replay(viz_wait_s)
            except KeyboardInterrupt:
                print("stopped", file=notes)
    return 0


class _LiveView:
    """``dipmpc push --viz``: a :class:`dipmpc.viz.Viewer` fed a trial's ticks at the animation rate.

    :meth:`show` takes every tick but sends a frame only when one is due (``DEFAULT_FPS`` frames per second of
    simulated time, and whenever the push starts or ends, so that a push shorter than a frame still shows):
    a frame costs about 10 ms, a tick about 1 ms. The frames sent are kept for :meth:`replay`. While the view is
    open, ``kill`` (SIGTERM) stops the command as Ctrl-C does, so that the viewer's server ends with it rather than
    outliving it.
    """

    def __init__(self, robot: Humanoid):
        from .viz import Viewer
        from .viz.recording import DEFAULT_FPS

        self.frame_period_s = 1.0 / DEFAULT_FPS
        self.viewer = Viewer(robot)
        self._frames: list[tuple[float, dict]] = []
        self._next_time_s = -math.inf
        self._pushing = False

    def show(self, tick: PushTick) -> None:
        """Show ``tick`` if a frame is due."""
        from .viz import Push

        pushing = bool(tick.push_force_n.any())
        if tick.time_s < self._next_time_s - 1e-9 and pushing == self._pushing:
            return
        shown = {
            "q": tick.q, "v": tick.v, "cop_m": tick.cop_m, "pendulum": tick.pendulum,
            "push": Push(tick.push_point_m, tick.push_force_n) if pushing else None,
        }  # fmt: skip
        self.viewer.show(**shown)
        self._frames.append((tick.time_s, shown))
        self._pushing = pushing
        # Frames on a fixed grid of simulated time: a 1 ms tick does not divide a frame, so counting a frame from the
        # tick it was shown at would drift to a lower rate.
        self._next_time_s = (math.floor(tick.time_s / self.frame_period_s + 1e-6) + 1) * self.frame_period_s

    def replay(self, seconds: float) -> None:
        """Show the frames shown so far again in real time, over and over, for ``seconds`` (s)."""
        deadline = time.monotonic() + seconds
        first_s = self._frames[0][0]
        while True:
            start = time.monotonic()
            for time_s, shown in self._frames:
                time.sleep(max(0.0, min(start + time_s - first_s, deadline) - time.monotonic()))
                if time.monotonic() >= deadline:
                    return
                self.viewer.show(**shown)

    def __enter__(self) -> "_LiveView":
        from .signals import sigterm_as_interrupt

        self._sigterm_as_interrupt = sigterm_as_interrupt()
        self._sigterm_as_interrupt.__enter__()
        return self

    def __exit__(self, *exc_info) -> None:
        try:
            self.viewer.close()
        finally:
            self._sigterm_as_interrupt.__exit__(*exc_info)
