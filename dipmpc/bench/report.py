"""The push-recovery benchmark's files: ``results.json``, ``results.md`` (with its targets checked) and
``j_max.png``, each written atomically."""

from __future__ import annotations

import math
import shlex
from pathlib import Path
from typing import Sequence

from ..atomic import write_atomic, write_json_atomic, write_text_atomic

# What the strategies must recover, each against a reference in the same cell: (strategy, reference, factor,
# margin N·s, directions or None for every direction measured); met when J_max >= factor * reference + margin.
# The MPC's strategies must beat the joint-PD posture hold and the plain whole-body QP clearly, and pay step by
# step where the template says they do (forward and backward: a hip beats an ankle, the mass shifts beat a hip).
TARGETS = (
    ("full", "pd", 1.5, 0.0, None),
    ("full", "com", 1.2, 0.0, None),
    ("full", "hip", 1.0, 1.0, ("forward", "backward")),
    ("hip", "ankle", 1.0, 1.0, ("forward", "backward")),
    ("full", "full-arms-tied", 1.0, 0.0, None),
)
# A first failure at a push of at most this share of the ankle bound whose largest |torque| / limit reached the
# ratio says so: the robot's actuators, not its balance, gave out (a falling robot saturates them anyway).
SATURATED_TORQUE_RATIO = 0.99
SMALL_PUSH_SHARE = 0.25
_COLORS = {"pd": "0.6", "com": "0.3", "ankle": "tab:blue", "hip": "tab:green", "full": "tab:red", "full-arms-tied": "tab:orange"}


def benchmark_command(
    robots: Sequence[str], directions: Sequence[str], strategies: Sequence[str], duration_s: float,
    out_dir: str | Path, resolution_ns: float, settle_s: float, observe_s: float, actuation: str | None = None,
    planning: str = "inline", plan_latency_ticks: int | None = None,
) -> str:  # fmt: skip
    """The ``dipmpc bench push`` command line that regenerates these results."""
    from .push_recovery import DEFAULT_RESOLUTION_NS
    from ..push import DEFAULT_OBSERVE_S, DEFAULT_SETTLE_S

    words = ["dipmpc", "bench", "push", "--robots", *dict.fromkeys(robots), "--directions", *dict.fromkeys(directions),
             "--strategies", *dict.fromkeys(strategies), "--duration", f"{duration_s:g}"]  # fmt: skip
    options = (("--resolution", resolution_ns, DEFAULT_RESOLUTION_NS), ("--settle", settle_s, DEFAULT_SETTLE_S),
               ("--observe", observe_s, DEFAULT_OBSERVE_S))  # fmt: skip
    for option, value, default in options:
        if value != default:
            words += [option, f"{value:g}"]
    if actuation is not None:
        words += ["--actuation", actuation]
    if planning != "inline":
        words += ["--planning", planning]
    if plan_latency_ticks is not None:
        words += ["--plan-latency", str(plan_latency_ticks)]
    words += ["--out", str(out_dir)]
    return shlex.join(words)


def write_results(results: dict, out_dir: str | Path) -> list[Path]:
    """Write ``results.json``, ``results.md`` and ``j_max.png`` into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    return [
        write_json_atomic(out_dir / "results.json", results),
        write_text_atomic(out_dir / "results.md", format_markdown(results)),
        plot_j_max(results["rows"], out_dir / "j_max.png", results.get("references")),
    ]


def _j_max_text(row: dict) -> str:
    text = f"{row['j_max_ns']:g}"
    if row["censored"]:
        text = f"≥ {text}"
    if not row["monotone"]:
        text += " *"
    return text


def format_markdown(results: dict) -> str:
    """The table a person reads, the push points, and the targets."""
    protocol = results["protocol"]
    references = _references(results)
    lines = [
        "# Push recovery: J_max per robot, direction and strategy",
        "",
        f"`{results['command']}`",
        "",
        f"Protocol: stand {protocol['settle_s']:g} s on both feet, push horizontally with a rectangular "
        f"force for {protocol['push_duration_s']:g} s, then {protocol['observe_s']:g} s in which the robot must "
        f"neither fall nor step. J_max (N·s) is found by bisection to {protocol['resolution_ns']:g} N·s, bracketed "
        "from the analytic bounds; every impulse tried below J_max survived, and J_max + the resolution failed.",
        "",
        "Actuation: " + ", ".join(f"{robot} {mode}" for robot, mode in results.get("actuation", {}).items())
        + " (torque: the whole-body inverse-dynamics QP; position: IK and joint impedance; `pd` is the joint "
          "impedance in both).",
        "",
        "Where the benchmark pushes: at the CoM of the heaviest trunk body, above the CoM; "
        + ("the bounds (the robot as one rigid body, with a hip flywheel for ankle + hip) and the template's "
           "J_max (its MPC on the robot's pendulum) are for a push there:" if references else
           "the bounds assume a push at the CoM:"),
        "",
    ]
    for robot, point in results["push_points"].items():
        above = point["height_m"] - point["com_height_m"]
        lines.append(f"- {robot}: `{point['body']}`, {point['height_m']:.3f} m above the ground, {above:.3f} m "
                     f"above the CoM ({point['com_height_m']:.3f} m).")  # fmt: skip
    template_header = ("template J_max N·s | robot / template | ", "---: | ---: | ") if references else ("", "")
    lines += [
        "",
        "| robot | direction | strategy | J_max N·s | ankle bound N·s | J_max / ankle | ankle + hip bound N·s "
        f"| J_max / ankle + hip | {template_header[0]}trials | first failure |",
        f"| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | {template_header[1]}---: | --- |",
    ]
    notes = []
    for row in results["rows"]:
        failure = "none up to the largest impulse tried"
        if row["first_failure_ns"] is not None:
            failure = f"{row['first_failure_ns']:g} N·s: {row['first_failure_reason']}{_saturation(row)}"
        reference = references.get((row["robot"], row["direction"], row["strategy"]), row)
        ankle, ankle_hip, j_max = reference["ankle_bound_ns"], reference["ankle_hip_bound_ns"], row["j_max_ns"]
        template = ""
        if references:
            template_j_max = reference["template_j_max_ns"]
            kept = j_max / template_j_max if template_j_max else math.inf
            template = "– | – | " if template_j_max is None else f"{template_j_max:g} | {kept:.2f} | "
        lines.append(
            f"| {row['robot']} | {row['direction']} | {row['strategy']} | {_j_max_text(row)} "
            f"| {ankle:.1f} | {j_max / ankle:.2f} | {ankle_hip:.1f} | {j_max / ankle_hip:.2f} | {template}"
            f"{row['trials']} | {failure} |"
        )
        if not row["monotone"]:
            survived = ", ".join(f"{j:g}" for j in row["survived_above_first_failure_ns"])
            notes.append(f"{row['robot']} {row['direction']} {row['strategy']}: survived {survived} N·s, above "
                         f"the first failure at {row['first_failure_ns']:g} N·s")  # fmt: skip
    if notes:
        lines += ["", "\\* Survival was not monotone in the impulse:", "", *(f"- {note}" for note in notes)]
    lines += ["", "## Targets", "", *format_targets(results["rows"])]
    return "\n".join(lines) + "\n"


def _references(results: dict) -> dict:
    """The reference figures at the push point (:mod:`dipmpc.bench.references`) by cell; none in older results."""
    return {(r["robot"], r["direction"], r["strategy"]): r for r in results.get("references", [])}


def _saturation(row: dict) -> str:
    """What a first failure's torques say: nothing, or that a small push saturated a joint."""
    metrics = row.get("at_first_failure") or {}
    ratio = metrics.get("max_torque_ratio")
    share = row["first_failure_ns"] / row["ankle_bound_ns"]
    if ratio is None or ratio < SATURATED_TORQUE_RATIO or share > SMALL_PUSH_SHARE:
        return ""
    return (f"; joint torques saturated under a small push ({share:.2f} of the ankle bound, max |torque| / limit "
            f"{ratio:.2f})")  # fmt: skip


def format_targets(rows: Sequence[dict]) -> list[str]:
    """The :data:`TARGETS` as markdown lines: met or missed, and by how much."""
    j_max = {(row["robot"], row["direction"], row["strategy"]): row["j_max_ns"] for row in rows}
    lines = ["| robot | direction | target | measured | met |", "| --- | --- | --- | --- | --- |"]
    missing = set()
    for robot in dict.fromkeys(row["robot"] for row in rows):
        for strategy, reference, factor, margin_ns, directions in TARGETS:
            measured = [row["direction"] for row in rows if row["robot"] == robot and row["strategy"] == strategy]
            for direction in directions or dict.fromkeys(measured):
                key, reference_key = (robot, direction, strategy), (robot, direction, reference)
                if key not in j_max or reference_key not in j_max:
                    missing.add(f"{strategy} and {reference}" + ("" if directions is None else f" {direction}"))
                    continue
                value, needed = j_max[key], factor * j_max[reference_key] + margin_ns
                ratio = value / j_max[reference_key] if j_max[reference_key] > 0 else math.inf
                target = f"{strategy} ≥ {factor:g} × {reference}" if factor != 1.0 else f"{strategy} ≥ {reference}"
                target += f" + {margin_ns:g} N·s" if margin_ns else ""
                met = "yes" if value >= needed else f"no: short by {needed - value:g} N·s"
                lines.append(f"| {robot} | {direction} | {target} | {value:g} vs {needed:g} N·s "
                             f"({ratio:.2f} ×) | {met} |")  # fmt: skip
    lines = lines if len(lines) > 2 else []
    if missing:
        lines += [""] if lines else []
        lines += ["Not checked, for want of rows: " + "; ".join(sorted(missing)) + " (run those strategies)."]
    return lines


def plot_j_max(rows: Sequence[dict], path: str | Path, references: Sequence[dict] | None = None) -> Path:
    """Bars of J_max per direction and strategy, one panel per robot, with the two analytic bounds as lines (those
    of ``references``, at the push point, when given)."""
    # A bare Figure renders with Agg and leaves pyplot's global state (and the user's backend) alone.
    from matplotlib.figure import Figure

    template = {(r["robot"], r["direction"], r["strategy"]): r["template_j_max_ns"] for r in references or ()}
    robots = list(dict.fromkeys(row["robot"] for row in rows))
    figure = Figure(figsize=(10, 3.6 * len(robots)), constrained_layout=True)
    axes = figure.subplots(len(robots), 1, squeeze=False)[:, 0]
    for axis, robot in zip(axes, robots):
        own = [row for row in rows if row["robot"] == robot]
        directions = list(dict.fromkeys(row["direction"] for row in own))
        strategies = list(dict.fromkeys(row["strategy"] for row in own))
        width = 0.8 / len(strategies)
        template_labelled = False
        for d, direction in enumerate(directions):
            for s, strategy in enumerate(strategies):
                row = next((r for r in own if r["direction"] == direction and r["strategy"] == strategy), None)
                if row is not None:
                    axis.bar(d - 0.4 + (s + 0.5) * width, row["j_max_ns"], width, color=_COLORS.get(strategy),
                             label=strategy if d == 0 else None, hatch="//" if row["censored"] else None)  # fmt: skip
                    if (template_j_max := template.get((robot, direction, strategy))) is not None:
                        left = d - 0.4 + s * width
                        axis.hlines(template_j_max, left, left + width, colors="k", linewidths=2.5,
                                    label=None if template_labelled else "template J_max")  # fmt: skip
                        template_labelled = True
            bound_row = next(r for r in references or own if r["robot"] == robot and r["direction"] == direction)
            for key, style, label in (("ankle_bound_ns", "--", "ankle bound"),
                                      ("ankle_hip_bound_ns", ":", "ankle + hip bound")):  # fmt: skip
                axis.hlines(bound_row[key], d - 0.45, d + 0.45, colors="k", linestyles=style,
                            label=label if d == 0 else None)  # fmt: skip
        axis.set_xticks(range(len(directions)), directions)
        axis.set_ylabel("J_max (N·s)")
        axis.set_title(f"{robot}: largest push survived, {own[0]['push_duration_s']:g} s push")
        axis.grid(True, axis="y", alpha=0.3)
        axis.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    return write_atomic(path, lambda temporary: figure.savefig(temporary, format="png", dpi=100))
