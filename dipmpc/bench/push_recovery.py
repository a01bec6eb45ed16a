"""The push-recovery benchmark: J_max per robot, direction and strategy, beside the bounds.

For every cell (robot, direction, strategy) an :class:`~dipmpc.bench.search.ImpulseSearch` finds the largest impulse
survived, bracketing from the analytic ankle and ankle + hip bounds of :mod:`dipmpc.bounds`; each trial is one
:func:`dipmpc.push.run_push`. The trials run on a local process pool (each worker loads a robot once and reuses its
simulation) or on a Dask cluster, and are journaled in ``DIR/trials.jsonl`` so that an interrupted run resumes.
A trial's journal key holds every input that changes its outcome, including fingerprints of the code a trial runs
and of the robot's files: after an edit of the controller, the trials run again.

    run_push_benchmark(["talos"], ["forward"], ["pd", "full"], out_dir="results/push_recovery")
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
import time
from concurrent.futures import Executor
from dataclasses import dataclass
from functools import lru_cache
from importlib.metadata import version
from pathlib import Path
from typing import Iterator, Sequence

from ..bounds import DIRECTIONS, ankle_bound_ns, ankle_hip_bound_ns, push_geometry
from ..controller import ACTUATIONS, default_actuation
from ..planning import PLANNING
from ..errors import DipmpcError
from ..push import DEFAULT_OBSERVE_S, DEFAULT_PUSH_DURATION_S, DEFAULT_SETTLE_S, direction_degrees, run_push
from .journal import TrialJournal
from .processes import local_pool
from .search import DEFAULT_CHECK_FRACTIONS, ImpulseSearch
from .sweep import run_searches

# The benchmark's strategies: the controller's strategy and whether the arms are tied.
STRATEGY_CELLS = {
    "pd": ("pd", False),
    "com": ("com", False),
    "ankle": ("ankle", False),
    "hip": ("hip", False),
    "full": ("full", False),
    "full-arms-tied": ("full", True),
}
DEFAULT_ROBOTS = ("talos", "g1")
DEFAULT_DIRECTIONS = ("forward", "backward", "left", "right")
DEFAULT_RESOLUTION_NS = 1.0
DEFAULT_OUT_DIR = "results/push_recovery"
JOURNAL_NAME = "trials.jsonl"
# Sources of the package that no trial runs: editing them leaves the journaled trials valid.
_NOT_IN_TRIALS = ("viz/", "analysis/", "bench/report.py", "bench/processes.py", "cli.py", "mocap.py", "signals.py")
# Libraries whose version can change a trial's numbers.
_TRIAL_LIBRARIES = ("mujoco", "pin", "proxsuite", "numpy", "scipy")
# The metrics of a trial that a row quotes, at J_max and at the first failure (wall time is not: it varies).
_ROW_METRICS = (
    "failure", "max_com_displacement_m", "min_cop_margin_m", "max_hip_angle_deg", "k1_range", "k2_range",
    "max_torque_ratio", "max_foot_slide_m", "max_foot_lift_m", "holding_ticks", "controller_message", "sim_time_s",
)  # fmt: skip


@dataclass(frozen=True)
class PushCell:
    """One row of the benchmark: a robot (name or path), a direction (as given) and a strategy of
    :data:`STRATEGY_CELLS`."""

    robot: str
    direction: str
    strategy: str


@dataclass(frozen=True)
class PushTrialSpec:
    """Everything that decides a trial's outcome; what a worker runs and what the journal is keyed by."""

    robot: str
    strategy: str
    arms_tied: bool
    actuation: str
    direction_deg: float
    impulse_ns: float
    duration_s: float
    settle_s: float
    observe_s: float
    code_fingerprint: str
    robot_fingerprint: str
    planning: str = "inline"
    plan_latency_ticks: int | None = None


# --- fingerprints ------------------------------------------------------------------------------------------------


@lru_cache(maxsize=None)
def code_fingerprint() -> str:
    """A hash of the dipmpc sources a trial runs and of the versions of the libraries it runs on."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        relative = path.relative_to(root).as_posix()
        if any(relative == skip or relative.startswith(skip) for skip in _NOT_IN_TRIALS):
            continue
        digest.update(relative.encode() + b"\0" + path.read_bytes() + b"\0")
    for library in _TRIAL_LIBRARIES:
        digest.update(f"{library}=={version(library)}\0".encode())
    return digest.hexdigest()[:16]


def robot_fingerprint(robot) -> str:
    """A hash of the files a robot is built from: its configuration (if it has one) and its URDF."""
    digest = hashlib.sha256()
    for path in (Path(robot.config.source), Path(robot.config.urdf)):
        if path.is_file():
            digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


# --- the worker's side -------------------------------------------------------------------------------------------

# Per thread (a Dask worker may run several), the robots loaded so far with their simulations.
_worker_state = threading.local()


def _worker_robot(name: str):
    from .. import load_robot
    from ..sim import Simulation

    robots = _worker_state.__dict__.setdefault("robots", {})
    if name not in robots:
        robot = load_robot(name)
        robots[name] = (robot, Simulation(robot), robot_fingerprint(robot))
    return robots[name]


def run_trial(spec: PushTrialSpec) -> dict:
    """Run one trial (in a worker): :meth:`dipmpc.push.PushResult.as_dict` of its result."""
    robot, simulation, fingerprint = _worker_robot(spec.robot)
    if (spec.code_fingerprint, spec.robot_fingerprint) != (code_fingerprint(), fingerprint):
        raise DipmpcError(
            f"this worker (pid {os.getpid()}) runs other dipmpc code or robot files than the process that sent the "
            f"trial (code {code_fingerprint()} vs {spec.code_fingerprint}, {spec.robot} {fingerprint} vs "
            f"{spec.robot_fingerprint}): install the same dipmpc, libraries and robots on every worker"
        )
    result = run_push(
        robot, spec.strategy, spec.impulse_ns, spec.direction_deg, spec.duration_s, spec.arms_tied,
        settle_s=spec.settle_s, observe_s=spec.observe_s, simulation=simulation, actuation=spec.actuation,
        controller_options={"planning": spec.planning, "plan_latency_ticks": spec.plan_latency_ticks},
    )  # fmt: skip
    return result.as_dict()


# --- the benchmark -----------------------------------------------------------------------------------------------


def default_workers() -> int:
    """The CPUs this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextlib.contextmanager
def trial_executor(workers: int, scheduler: str | None = None) -> Iterator[tuple[Executor, str]]:
    """Where the trials run, and a description of it: ``workers`` local processes, or the Dask cluster whose
    scheduler is at ``scheduler`` (e.g. ``tcp://10.0.0.5:8786``)."""
    if scheduler is None:
        if workers < 1:
            raise DipmpcError(f"--workers must be at least 1, got {workers}")
        with local_pool(workers) as pool:
            yield pool, f"{workers} local process{'es' if workers > 1 else ''}"
        return
    try:
        from distributed import Client
    except ImportError:
        raise DipmpcError(
            "--scheduler needs Dask's distributed package: pip install 'dipmpc[distributed]'"
        ) from None
    try:
        client = Client(scheduler, timeout="10s")
    except OSError as error:
        raise DipmpcError(
            f"cannot reach the Dask scheduler at {scheduler!r} ({error}): start one (`dask scheduler`, then "
            "`dask worker ADDRESS` on each machine) or fix the address"
        ) from None
    with client:
        yield client.get_executor(pure=False), f"the Dask cluster at {scheduler}"


def _direction_label(direction: str | float) -> str:
    """The name of a direction, or its angle in degrees."""
    if isinstance(direction, str) and direction in DIRECTIONS:
        return direction
    return f"{direction_degrees(direction):g}"


def _cells(robots: Sequence[str], directions: Sequence[str | float], strategies: Sequence[str],
           actuations: dict[str, str]) -> list[PushCell]:  # fmt: skip
    """The benchmark's cells; ``com`` (a torque-level controller) only for the robots run in torque mode."""
    unknown = [s for s in strategies if s not in STRATEGY_CELLS]
    if unknown:
        raise DipmpcError(f"unknown strategies {', '.join(unknown)}: use some of {', '.join(STRATEGY_CELLS)}")
    try:
        labels = list(dict.fromkeys(_direction_label(d) for d in directions))
    except ValueError as error:
        raise DipmpcError(str(error)) from None
    cells = [PushCell(r, d, s) for r in dict.fromkeys(robots) for d in labels for s in dict.fromkeys(strategies)
             if not (STRATEGY_CELLS[s][0] == "com" and actuations[r] != "torque")]  # fmt: skip
    if not cells:
        raise DipmpcError("strategy com needs torque actuation: add other strategies or run in torque mode")
    return cells


def run_push_benchmark(
    robots: Sequence[str] = DEFAULT_ROBOTS,
    directions: Sequence[str | float] = DEFAULT_DIRECTIONS,
    strategies: Sequence[str] = tuple(STRATEGY_CELLS),
    duration_s: float = DEFAULT_PUSH_DURATION_S,
    out_dir: str | Path = DEFAULT_OUT_DIR,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    resolution_ns: float = DEFAULT_RESOLUTION_NS,
    settle_s: float = DEFAULT_SETTLE_S,
    observe_s: float = DEFAULT_OBSERVE_S,
    check_fractions: Sequence[float] = DEFAULT_CHECK_FRACTIONS,
    progress: bool = True,
    actuation: str | None = None,
    planning: str = "inline",
    plan_latency_ticks: int | None = None,
) -> dict:
    """Find J_max for every robot, direction and strategy; write ``results.json``, ``results.md`` and
    ``j_max.png`` into ``out_dir`` (atomically) and return what ``results.json`` holds.

    Args:
        robots: Robot names (or robot files) as :func:`dipmpc.load_robot` takes them.
        directions: ``forward``, ``backward``, ``left``, ``right`` or degrees from +x toward +y.
        strategies: Keys of :data:`STRATEGY_CELLS`.
        duration_s: Push duration (s).
        out_dir: Folder of the results and of the trial journal (``trials.jsonl``): rerunning the same command
            there resumes, reusing every trial already journaled.
        workers: Local worker processes (default: the CPUs this process may use, at most one per cell).
        scheduler: Address of a Dask scheduler: run the trials on that cluster instead of locally.
        resolution_ns: Resolution of the bisection (N s).
        settle_s, observe_s: Standing before the push and watching after it (s); the protocol's 1 s and 4 s.
        check_fractions: Fractions of J_max retried after the bisection (see :mod:`dipmpc.bench.search`).
        progress: Show a progress bar on stderr.
        actuation: ``"torque"`` or ``"position"`` for every robot; by default each robot's own
            (:func:`~dipmpc.controller.default_actuation`). ``com`` runs only in torque mode: its cells are left
            out for robots in position mode.
        planning: Where each trial's controller runs its MPC (:mod:`dipmpc.planning`): ``"inline"`` (the
            protocol's, whatever the controller's default) or ``"background"`` (a worker process per trial beside
            it, its plans taken ``plan_latency_ticks`` ticks late, by default the controller's).
    """
    from .. import load_robot
    from ..sim import Simulation
    from .references import PushReferences
    from .report import benchmark_command, write_results

    start = time.perf_counter()
    if actuation is not None and actuation not in ACTUATIONS:
        raise DipmpcError(f"unknown actuation {actuation!r}: use one of {', '.join(ACTUATIONS)}")
    if planning not in PLANNING:
        raise DipmpcError(f"unknown planning {planning!r}: use one of {', '.join(PLANNING)}")
    if plan_latency_ticks is not None and planning != "background":
        raise DipmpcError("a plan latency is for background planning: add --planning background")
    loaded = {name: load_robot(name) for name in dict.fromkeys(robots)}
    actuations = {name: actuation or default_actuation(robot) for name, robot in loaded.items()}
    cells = _cells(robots, directions, strategies, actuations)
    fingerprints = {name: robot_fingerprint(robot) for name, robot in loaded.items()}
    bounds = {}
    for cell in cells:
        if (cell.robot, cell.direction) not in bounds:
            geometry = push_geometry(loaded[cell.robot], direction_degrees(cell.direction))
            bounds[cell.robot, cell.direction] = (ankle_bound_ns(geometry, duration_s),
                                                  ankle_hip_bound_ns(geometry, duration_s))  # fmt: skip
    searches = {
        cell: ImpulseSearch(bounds[cell.robot, cell.direction], resolution_ns, check_fractions=check_fractions)
        for cell in cells
    }  # fmt: skip
    code = code_fingerprint()

    def make_spec(cell: PushCell, impulse_ns: float) -> PushTrialSpec:
        strategy, arms_tied = STRATEGY_CELLS[cell.strategy]
        return PushTrialSpec(cell.robot, strategy, arms_tied, actuations[cell.robot], direction_degrees(cell.direction),
                             impulse_ns, duration_s, settle_s, observe_s, code, fingerprints[cell.robot],
                             planning, plan_latency_ticks)  # fmt: skip

    out_dir = Path(out_dir)
    journal = TrialJournal(out_dir / JOURNAL_NAME)
    workers = min(default_workers() if workers is None else workers, len(cells))
    with trial_executor(workers, scheduler) as (executor, where):
        degrees = {cell.direction: direction_degrees(cell.direction) for cell in cells}
        references = PushReferences(cells, loaded, degrees, duration_s, executor, journal, code, fingerprints)
        stats = run_searches(searches, make_spec, run_trial, executor, journal, progress, "push cells")
        reference_rows = references.rows()
    labels = robot_labels(loaded)
    # Rows and references are matched by the robot's label, as the tables name it (not by the path given).
    for reference in reference_rows:
        reference["robot"] = labels[reference["robot"]]
    rows = [_row(cell, labels[cell.robot], actuations[cell.robot], searches[cell], stats.trials[cell],
                 bounds[cell.robot, cell.direction], duration_s) for cell in cells]  # fmt: skip
    push_points = {}
    for name, robot in loaded.items():
        simulation = Simulation(robot)
        push_points[labels[name]] = {
            "body": simulation.push_point_body,
            "height_m": float(simulation.push_point_m()[2]),
            "com_height_m": float(robot.com(robot.q_standing)[2]),
        }
    trial_wall_s = {}
    for cell in cells:
        label = f"{labels[cell.robot]} {cell.direction} {cell.strategy}"
        trial_wall_s[label] = sum(result["wall_time_s"] for result in stats.trials[cell].values())
    results = {
        "command": benchmark_command(robots, [c.direction for c in cells], strategies, duration_s, out_dir,
                                     resolution_ns, settle_s, observe_s, actuation, planning,
                                     plan_latency_ticks),  # fmt: skip
        "actuation": {labels[name]: mode for name, mode in actuations.items()},
        "planning": planning,
        "plan_latency_ticks": plan_latency_ticks,
        "protocol": {
            "settle_s": settle_s,
            "push_duration_s": duration_s,
            "observe_s": observe_s,
            "resolution_ns": resolution_ns,
            "check_fractions": list(check_fractions),
            "success": "no fall (base height and tilt, no body but the feet on the ground) and no step (no foot "
                       "slides or lifts off by more than 5 mm) from the push to the end",
        },  # fmt: skip
        "push_points": push_points,
        "code_fingerprint": code,
        "rows": rows,
        "references": reference_rows,
        "timing": {
            "where": where,
            "trials_run": stats.run,
            "trials_journaled": stats.reused,
            "wall_time_s": time.perf_counter() - start,
            "trial_wall_time_s": trial_wall_s,
        },
    }
    write_results(results, out_dir)
    return results


def robot_labels(loaded: dict) -> dict[str, str]:
    """The name each robot goes by in the tables and plots: its own (a URDF's ``<robot name>``), with the end of
    its file's path beside it where two robots share one, as many folders as tell them apart (``iCub
    (iCubGenova04/model.urdf)``), never the user's whole path."""
    labels = {}
    for name in {robot.name for robot in loaded.values()}:
        given = [key for key, robot in loaded.items() if robot.name == name]
        if len(given) == 1:
            labels[given[0]] = name
            continue
        parts = {key: Path(key).parts for key in given}
        depth = 1
        while depth < max(len(p) for p in parts.values()) and len({p[-depth:] for p in parts.values()}) < len(given):
            depth += 1
        labels.update({key: f"{name} ({'/'.join(parts[key][-depth:])})" for key in given})
    return {key: labels[key] for key in loaded}


def _row(cell: PushCell, robot_label: str, actuation: str, search: ImpulseSearch, trials: dict[float, dict],
         bounds: tuple[float, float], duration_s: float) -> dict:  # fmt: skip
    """One cell's line of ``results.json``: ``robot`` is ``robot_label``, ``robot_file`` the robot as given."""
    strategy, arms_tied = STRATEGY_CELLS[cell.strategy]
    j_max = search.j_max_ns
    ankle, ankle_hip = bounds
    first_failure = search.first_failure_ns

    def metrics(impulse_ns: float | None) -> dict | None:
        result = trials.get(impulse_ns)
        return None if result is None else {name: result[name] for name in _ROW_METRICS}

    return {
        "robot": robot_label,
        "robot_file": cell.robot,
        "direction": cell.direction,
        "direction_deg": direction_degrees(cell.direction),
        "strategy": cell.strategy,
        "controller": strategy,
        "arms_tied": arms_tied,
        "actuation": actuation,
        "push_duration_s": duration_s,
        "j_max_ns": j_max,
        "censored": search.censored,
        "ankle_bound_ns": ankle,
        "ankle_hip_bound_ns": ankle_hip,
        "j_max_over_ankle_bound": j_max / ankle,
        "j_max_over_ankle_hip_bound": j_max / ankle_hip,
        "trials": len(trials),
        "first_failure_ns": first_failure,
        "first_failure_reason": None if first_failure is None else trials[first_failure]["failure"],
        "monotone": not search.survived_above_ns,
        "survived_above_first_failure_ns": search.survived_above_ns,
        "impulses_tried": [[impulse, survived] for impulse, survived in search.outcomes.items()],
        "at_j_max": metrics(j_max),
        "at_first_failure": metrics(first_failure),
    }

