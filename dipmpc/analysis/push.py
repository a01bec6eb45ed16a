"""The paper's indicators on a simulated push, with the arms free and with the arms tied (``docs/analysis.md``).

:func:`push_motion` runs one push-recovery trial (:func:`dipmpc.push.run_push`, the protocol of ``docs/protocol.md``),
samples the measured configurations from the first tick of the push to the end of the trial at 100 Hz, and computes the
indicators of :mod:`.indicators` from them (:func:`~dipmpc.analysis.configuration_indicators`). "Arms tied" is
the controller's own condition: it locks the arm joints at their standing angles relative to the trunk
(``arms_tied=True``); the servos still give a little under the push, which :attr:`PushMotion.arm_deviation_rad`
shows.

Which CoM coordinate: the paper correlates the vertical CoM motion of a gait. Standing on both feet, the two CoMs
barely move vertically (about 1 mm peak to peak for TALOS after a 15 N s push); along the push they move by
centimetres, and that is where the two bodies can move differently (a hip strategy sends them opposite ways).
Both are computed; the table (:func:`format_push_table`) shows ρ of the horizontal coordinate along the push
(``x`` for a forward or backward push, ``y`` for a sideways one), with the vertical ρ beside it.

    motions, rows = analyse_push(load_robot("talos"), "full", impulse_ns=15.0, direction="forward")
    print(format_push_table(rows))
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..bounds import DIRECTIONS, direction_plane
from ..humanoid import Humanoid
from ..push import DEFAULT_OBSERVE_S, DEFAULT_PUSH_DURATION_S, DEFAULT_SETTLE_S, PushResult, PushTick, run_push
from ..sim import Simulation
from .indicators import MotionIndicators, configuration_indicators
from .paper import _range, _table

#: The two conditions, as in the paper: arms moving as the controller moves them, and locked to the trunk.
PUSH_ARMS = ("free", "tied")
#: The push analysed by ``benchmarks/paper_reproduction.py`` and, by default, ``dipmpc analyze --push``.
DEFAULT_ROBOT = "talos"
DEFAULT_STRATEGY = "full"
DEFAULT_IMPULSE_NS = 15.0
DEFAULT_DIRECTION = "forward"
#: Sample period of the configurations (s): the paper's mocap rate is of this order, and a push's motion
#: (a recovery of about a second) is smooth at it.
SAMPLE_PERIOD_S = 0.01
_HORIZONTAL = {"sagittal": "x", "frontal": "y"}


@dataclass(frozen=True)
class PushMotion:
    """One simulated push and the paper's indicators of it, from the push on (SI units, world frame).

    Attributes:
        arms: ``"free"`` or ``"tied"``.
        result: The trial's outcome.
        time_s: Sample times (n, s); the first is the push's first tick.
        configurations: The measured configurations at those times (n x nq, Pinocchio order): what the
            indicators are computed from.
        arm_deviation_rad: Each arm joint's measured angle minus its standing angle (n x arm joints, rad).
        arm_reference_deviation_rad: The same for the angles the controller commanded (n x arm joints, rad);
            exactly zero with the arms tied.
        horizontal: Indicators of the CoMs' horizontal coordinate along the push (``x`` in the sagittal plane,
            ``y`` in the frontal one), rods in the push's plane.
        vertical: Indicators of the vertical coordinate (``z``, the paper's), rods in the push's plane.
    """

    arms: str
    result: PushResult
    time_s: np.ndarray
    configurations: np.ndarray
    arm_deviation_rad: np.ndarray
    arm_reference_deviation_rad: np.ndarray
    horizontal: MotionIndicators
    vertical: MotionIndicators

    @property
    def arm_motion_deg(self) -> float:
        """Largest measured change of an arm joint from its standing angle over the samples (deg)."""
        return math.degrees(float(np.abs(self.arm_deviation_rad).max(initial=0.0)))

    @property
    def arm_reference_motion_deg(self) -> float:
        """Largest commanded change of an arm joint from its standing angle over the samples (deg)."""
        return math.degrees(float(np.abs(self.arm_reference_deviation_rad).max(initial=0.0)))


def _arm_indices(robot: Humanoid) -> tuple[list[int], list[int]]:
    """Indices of the one-dimensional arm joints in a configuration (nq) and in a joint reference (nv - 6)."""
    model = robot.model
    joints = [joint for joint in robot.arm_joint_ids if model.nqs[joint] == 1]
    return [model.idx_qs[joint] for joint in joints], [model.idx_vs[joint] - 6 for joint in joints]


def push_motion(
    robot: Humanoid,
    strategy: str = DEFAULT_STRATEGY,
    impulse_ns: float = DEFAULT_IMPULSE_NS,
    direction: str | float = DEFAULT_DIRECTION,
    arms: str = "free",
    *,
    duration_s: float = DEFAULT_PUSH_DURATION_S,
    settle_s: float = DEFAULT_SETTLE_S,
    observe_s: float = DEFAULT_OBSERVE_S,
    simulation: Simulation | None = None,
) -> PushMotion:
    """Push ``robot`` once (:func:`dipmpc.push.run_push`) and compute the paper's indicators of the trial.

    Args:
        robot: The humanoid.
        strategy: The balance controller (``"full"``, ``"hip"``, ``"ankle"``, ``"pd"``).
        impulse_ns: Impulse of the push (N s).
        direction: ``forward``, ``backward``, ``left``, ``right`` or degrees from +x toward +y; it decides the
            plane of the rods and the horizontal coordinate.
        arms: ``"free"`` or ``"tied"`` (the controller locks the arm joints at their standing angles).
        duration_s, settle_s, observe_s: The push's duration, the standing before it and the watching after it
            (s), as in :func:`~dipmpc.push.run_push`.
        simulation: A :class:`~dipmpc.sim.Simulation` of ``robot`` to reuse; a new one otherwise.

    The configurations are sampled every :data:`SAMPLE_PERIOD_S` from the push's first tick to the end of the
    trial; a trial that fails stops there, and so do its samples (:attr:`PushResult.survived` says so).
    """
    if arms not in PUSH_ARMS:
        raise ValueError(f"arms must be one of {', '.join(PUSH_ARMS)}, got {arms!r}")
    sim = Simulation(robot) if simulation is None else simulation
    step_s = sim.timestep_s
    # run_push starts the push on this tick: the settling counted in whole time steps.
    push_step = round(settle_s / step_s)
    every = max(1, round(SAMPLE_PERIOD_S / step_s))
    q_arms, reference_arms = _arm_indices(robot)
    times, configurations, references = [], [], []

    def sample(tick: PushTick) -> None:
        steps_since_push = round(tick.time_s / step_s) - push_step
        if steps_since_push >= 0 and steps_since_push % every == 0:
            times.append(tick.time_s)
            configurations.append(tick.q)
            references.append(tick.command.q_ref[reference_arms])

    result = run_push(
        robot, strategy, impulse_ns, direction, duration_s, arms_tied=arms == "tied", settle_s=settle_s,
        observe_s=observe_s, simulation=sim, on_tick=sample,
    )  # fmt: skip
    if len(times) < 2:
        reason = result.failure or f"{duration_s + observe_s:g} s from the push on"
        raise ValueError(
            f"too short a trial for the indicators ({reason}): {len(times)} sample(s) at {SAMPLE_PERIOD_S:g} s "
            "intervals from the push on, and they need at least two"
        )
    time_s, configurations = np.array(times), np.array(configurations)
    plane, _ = direction_plane(result.direction_deg)
    standing = robot.q_standing[q_arms]
    return PushMotion(
        arms=arms,
        result=result,
        time_s=time_s,
        configurations=configurations,
        arm_deviation_rad=configurations[:, q_arms] - standing,
        arm_reference_deviation_rad=np.array(references) - standing,
        horizontal=configuration_indicators(robot, time_s, configurations, plane=plane,
                                            coordinate=_HORIZONTAL[plane]),  # fmt: skip
        vertical=configuration_indicators(robot, time_s, configurations, plane=plane, coordinate="z"),
    )


def push_label(arms: str) -> str:
    """The name of a push condition in tables and figures."""
    return f"push, arms {arms}"


def push_row(motion: PushMotion) -> dict:
    """One result row (for JSON): the trial (``robot``, ``strategy``, ``impulse_ns``, ``direction_deg``, ``arms``,
    ``survived``, ``failure``), ``rho`` of the horizontal coordinate and ``rho_vertical``, the rods' ranges
    (``k1_range``, ``k2_range``, ``lean1_range_deg``, ``lean2_range_deg``), ``arm_motion_deg`` and
    ``arm_reference_motion_deg``, then the rest of the horizontal summary."""
    result = motion.result
    summary = motion.horizontal.summary()
    keys = ("rho", "k1_range", "k2_range", "lean1_range_deg", "lean2_range_deg")
    return {
        "robot": result.robot, "strategy": result.strategy, "impulse_ns": result.impulse_ns,
        "direction_deg": result.direction_deg, "arms": motion.arms, "survived": result.survived,
        "failure": result.failure,
    } | {key: summary.pop(key) for key in keys} | {
        "rho_vertical": motion.vertical.rho, "arm_motion_deg": motion.arm_motion_deg,
        "arm_reference_motion_deg": motion.arm_reference_motion_deg,
    } | summary  # fmt: skip


def analyse_push(
    robot: Humanoid,
    strategy: str = DEFAULT_STRATEGY,
    impulse_ns: float = DEFAULT_IMPULSE_NS,
    direction: str | float = DEFAULT_DIRECTION,
    arms: tuple[str, ...] = PUSH_ARMS,
    *,
    progress=None,
    simulation: Simulation | None = None,
    **options,
) -> tuple[dict[str, MotionIndicators], list[dict]]:
    """:func:`push_motion` under each of ``arms``, in one simulation; ``progress`` wraps the iteration (e.g.
    ``tqdm``), ``options`` (``duration_s``, ``settle_s``, ``observe_s``) go to :func:`push_motion`.

    Returns the horizontal indicators keyed by :func:`push_label` (for
    :func:`~dipmpc.analysis.figures.write_figures`) and the rows (:func:`push_row`) in the same order.
    """
    simulation = Simulation(robot) if simulation is None else simulation
    motions, rows = {}, []
    for condition in arms if progress is None else progress(arms):
        motion = push_motion(robot, strategy, impulse_ns, direction, condition, simulation=simulation, **options)
        motions[push_label(condition)] = motion.horizontal
        rows.append(push_row(motion))
    return motions, rows


def _direction_name(degrees: float) -> str:
    names = {angle: name for name, angle in DIRECTIONS.items()}
    return names.get(degrees, f"{degrees:g} deg")


def format_push_table(rows: list[dict]) -> str:
    """The push rows as a table: ρ of both coordinates, the rods' k and lean ranges and how far the arms moved."""
    first = rows[0]
    coordinate = first["coordinate"]
    body = [[
        row["arms"], "yes" if row["survived"] else "no", f"{row['rho']:.4f}", f"{row['rho_vertical']:.4f}",
        f"{1e3 * row['lower_peak_to_peak_m']:.0f} / {1e3 * row['upper_peak_to_peak_m']:.0f}",
        _range(row["k1_range"], 100, 2), _range(row["k2_range"], 100, 2), _range(row["lean1_range_deg"]),
        _range(row["lean2_range_deg"]), f"{row['arm_motion_deg']:.2f} / {row['arm_reference_motion_deg']:.2f}",
    ] for row in rows]  # fmt: skip
    header = ["arms", "survived", f"rho {coordinate}", "rho z", f"{coordinate} p-p mm", "k1 %", "k2 %", "lean1 deg",
              "lean2 deg", "arms deg"]  # fmt: skip
    failures = [f"arms {row['arms']}: {row['failure']}" for row in rows if not row["survived"]]
    return "\n".join([
        f"Push recovery: {first['robot']}, strategy {first['strategy']}, {first['impulse_ns']:g} N s "
        f"{_direction_name(first['direction_deg'])} push, {first['duration_s']:.2f} s from the push on at "
        f"{1 / SAMPLE_PERIOD_S:g} Hz, {first['plane']} plane",
        f"rho {coordinate}: the CoMs along the push, where the two bodies move apart (shown); rho z: vertical, the "
        "paper's coordinate",
        f"{coordinate} p-p: lower / upper CoM peak to peak; arms: largest measured / commanded change of an arm joint "
        "from standing",
        *_table(header, body),
        *failures,
    ])  # fmt: skip
