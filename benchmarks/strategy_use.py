"""How much the robot uses its hip and its masses at J_max, beside its template at the template's own J_max.

For each robot and push direction this reads the robot's ``full`` row of a ``dipmpc bench push`` run
(``results.json``: the hip angle's largest change and the k1, k2 ranges of the trial at J_max, in the push's
plane) and sets beside it the same three figures on the template, for the same push at the torso:

- the offline optimum (:func:`dipmpc.optimum.largest_recoverable_push`): the trajectory that recovers from the
  largest push the model can take, which says how a body built like the pendulum should use its hip and masses;
- the template MPC (standing configuration) at its J_max from ``--template-json`` (the JSON of
  ``benchmarks/template_push.py``), simulated once more to read its trajectory.

The hip angle is ``θ2 - θ1``, its change measured from standing; ``k = d / l`` per rod. A robot that reconfigures
like its template moves them as far; one that stays stiff keeps the hip within a few degrees and k within 0.01.

    python benchmarks/strategy_use.py --robot-results docs/push_recovery/results.json \\
        --template-json docs/template_push_torso.json [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

import dipmpc
from dipmpc.atomic import write_json_atomic
from dipmpc.bench.template_push import CONTROL_PERIOD_S, DURATION_S, OBSERVE_S
from dipmpc.bounds import direction_plane
from dipmpc.limits import planar_limits
from dipmpc.mpc import CONFIGURATIONS, PlanarMPC
from dipmpc.optimum import largest_recoverable_push
from dipmpc.template import Push, TemplateSimulator, push_point_height_m

STRATEGY = "full"


def trajectory_use(q: np.ndarray, nominal: np.ndarray, l1_m: float, l2_m: float) -> dict:
    """The hip angle's largest change from ``nominal`` (deg) and the k1, k2 ranges along the rows ``q`` (T x 4)."""
    hip = q[:, 1] - q[:, 0]
    k1, k2 = q[:, 2] / l1_m, q[:, 3] / l2_m
    return {
        "max_hip_angle_deg": math.degrees(float(np.max(np.abs(hip - (nominal[1] - nominal[0]))))),
        "k1_range": [float(k1.min()), float(k1.max())],
        "k2_range": [float(k2.min()), float(k2.max())],
    }


def template_use(robot: dipmpc.Humanoid, direction: str, template_j_max_ns: float) -> dict:
    """The template's use of its hip and masses at the optimum and under its MPC at ``template_j_max_ns``."""
    plane, sign = direction_plane(direction)
    params, limits = robot.pendulum_parameters[plane], planar_limits(robot, plane)
    nominal = robot.pendulum_state(robot.q_standing).plane(plane).q
    height_m = push_point_height_m(robot, "torso") - params.ankle_height_m
    optimum = largest_recoverable_push(params, limits, nominal, STRATEGY, height_m, sign, DURATION_S)
    mpc = PlanarMPC(params, limits, nominal, STRATEGY, control_period_s=CONTROL_PERIOD_S,
                    **CONFIGURATIONS["standing"])  # fmt: skip
    push = Push(sign * template_j_max_ns / DURATION_S, DURATION_S, 0.0, height_m)
    run = TemplateSimulator(mpc.pendulum, limits).run(lambda t, q, dq: mpc.control(q, dq), nominal, push,
                                                      duration_s=DURATION_S + OBSERVE_S,
                                                      control_period_s=CONTROL_PERIOD_S)  # fmt: skip
    return {
        "optimum_ns": optimum.impulse_ns,
        "optimum": trajectory_use(np.asarray(optimum.q), nominal, params.l1_m, params.l2_m) if optimum.success else None,
        "template_j_max_ns": template_j_max_ns,
        "template_survived": run.survived,
        "template": trajectory_use(run.q, nominal, params.l1_m, params.l2_m),
    }


def _range(values) -> str:
    return f"{values[0]:.3f}–{values[1]:.3f}"


def markdown(rows: list[dict]) -> str:
    lines = [
        "| robot | push | robot J_max | hip ° | k1 | k2 | template MPC J_max | hip ° | k1 | k2 | optimum | hip ° | k1 | k2 |",
        "| --- | --- | ---: | ---: | --- | --- | ---: | ---: | --- | --- | ---: | ---: | --- | --- |",
    ]
    for row in rows:
        robot, template, optimum = row["robot_use"], row["template"], row["optimum"]
        cells = [row["robot"], row["direction"], f"{row['robot_j_max_ns']:g}", f"{robot['max_hip_angle_deg']:.1f}",
                 _range(robot["k1_range"]), _range(robot["k2_range"]), f"{row['template_j_max_ns']:g}",
                 f"{template['max_hip_angle_deg']:.1f}", _range(template["k1_range"]), _range(template["k2_range"]),
                 f"{row['optimum_ns']:.1f}"]  # fmt: skip
        if optimum is None:
            cells += ["–", "–", "–"]
        else:
            cells += [f"{optimum['max_hip_angle_deg']:.1f}", _range(optimum["k1_range"]), _range(optimum["k2_range"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot-results", required=True, type=Path, help="results.json of dipmpc bench push")
    parser.add_argument("--template-json", required=True, type=Path, help="JSON of benchmarks/template_push.py")
    parser.add_argument("--json", type=Path, help="write the rows here")
    parser.add_argument("--reuse", type=Path, help="an earlier --json: its template figures are reused where the "
                                                   "template's J_max is the same, only the robot's are read anew")
    args = parser.parse_args(argv)
    for path in (args.robot_results, args.template_json):
        if not path.is_file():
            parser.error(f"{path} does not exist: run the command that writes it first (see --help)")
    robot_rows = [row for row in json.loads(args.robot_results.read_text())["rows"]
                  if row["strategy"] == STRATEGY and row["at_j_max"] is not None]  # fmt: skip
    template_rows = {(row["robot"], row["direction"]): row for row in json.loads(args.template_json.read_text())
                     if row["strategy"] == STRATEGY}  # fmt: skip
    reused = {}
    if args.reuse is not None and args.reuse.is_file():
        reused = {(row["robot"], row["direction"], row["template_j_max_ns"]): row
                  for row in json.loads(args.reuse.read_text())}  # fmt: skip
    robots: dict[str, dipmpc.Humanoid] = {}
    rows = []
    for robot_row in tqdm(robot_rows, desc="cells", unit="cell"):
        name, direction = robot_row["robot"], robot_row["direction"]
        template_row = template_rows.get((name, direction))
        if template_row is None:
            print(f"no template row for {name} {direction}: skipped", file=sys.stderr)
            continue
        earlier = reused.get((name, direction, template_row["j_max_ns"]))
        if earlier is None:
            robot = robots.setdefault(name, dipmpc.load_robot(robot_row.get("robot_file", name)))
            template = template_use(robot, direction, template_row["j_max_ns"])
        else:
            template = {key: earlier[key] for key in ("optimum_ns", "optimum", "template_j_max_ns",
                                                      "template_survived", "template")}  # fmt: skip
        at_j_max = robot_row["at_j_max"]
        rows.append({
            "robot": name, "direction": direction, "actuation": robot_row.get("actuation"),
            "robot_j_max_ns": robot_row["j_max_ns"],
            "robot_use": {key: at_j_max[key] for key in ("max_hip_angle_deg", "k1_range", "k2_range")},
            **template,
        })  # fmt: skip
    print(markdown(rows))
    if args.json:
        write_json_atomic(args.json, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
