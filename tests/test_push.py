"""One push trial: success and failure of the naive pd baseline, determinism, the log, the CLI's JSON."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc.bounds import ankle_bound_ns, push_geometry
from dipmpc.push import direction_degrees, run_push, support_margin_m
from dipmpc.sim import Simulation

# Short protocol for tests (<= 3 s simulated per trial); the benchmark's is 1 s + 0.1 s + 4 s.
SETTLE_S, OBSERVE_S = 0.5, 1.5

ISSUE_6_FIELDS = {
    "survived": bool, "impulse_ns": float, "direction_deg": float, "strategy": str, "arms_tied": bool,
    "max_com_displacement_m": float, "min_cop_margin_m": float, "max_hip_angle_deg": float, "k1_range": list,
    "k2_range": list, "sim_time_s": float, "wall_time_s": float,
}  # fmt: skip

_simulations: dict[str, Simulation] = {}


def simulation(name: str) -> Simulation:
    if name not in _simulations:
        _simulations[name] = Simulation(cached_robot(name))
    return _simulations[name]


def push(name: str, impulse_ns: float, direction="forward", strategy="pd", **options):
    return run_push(cached_robot(name), strategy, impulse_ns, direction, settle_s=SETTLE_S, observe_s=OBSERVE_S,
                    simulation=simulation(name), **options)  # fmt: skip


def test_pd_survives_a_small_push_and_records_it():
    result = push("talos", 8.0, log_period_s=0.01)
    assert result.survived and result.failure is None and not (result.fell or result.stepped)
    assert result.sim_time_s == pytest.approx(SETTLE_S + 0.1 + OBSERVE_S)
    # The push moved the CoM forward, the CoP stayed inside the feet, the k stayed put (pd holds the posture).
    assert 0.005 < result.max_com_displacement_m < 0.1
    assert 0.0 < result.min_cop_margin_m < 0.105
    assert result.k1_range[0] <= result.k1_range[1] < result.k1_range[0] + 0.02
    assert result.max_foot_slide_m < 0.005 and result.max_torque_ratio < 1.0
    log = result.log
    pushing = np.linalg.norm(log.push_force_n, axis=1) > 0.0
    assert log.push_force_n[pushing, 0] == pytest.approx(8.0 / 0.1)
    assert log.time_s[pushing][0] == pytest.approx(SETTLE_S) and log.time_s[pushing][-1] < SETTLE_S + 0.1
    assert np.nanmax(log.com_m[:, 0]) - log.com_m[0, 0] == pytest.approx(result.max_com_displacement_m, abs=0.005)


def test_pd_fails_a_large_push_and_the_trial_stops_there():
    result = push("talos", 120.0)
    assert not result.survived and (result.fell or result.stepped)
    assert result.failure.startswith(("fell at", "stepped at"))
    assert result.sim_time_s < SETTLE_S + 0.1 + OBSERVE_S - 0.1  # stopped early
    assert result.max_com_displacement_m > 0.05


def test_a_push_to_the_left_moves_the_com_left():
    result = push("talos", 8.0, direction="left", log_period_s=0.01)
    assert result.survived and result.direction_deg == 90.0
    assert np.nanmax(result.log.com_m[:, 1]) - result.log.com_m[0, 1] > 0.005
    assert np.nanmax(np.abs(result.log.com_m[:, 0] - result.log.com_m[0, 0])) < 0.005


def test_trials_are_deterministic_whatever_ran_before():
    first = push("talos", 15.0, strategy="pd").as_dict()
    push("talos", 60.0, direction="backward")
    again = push("talos", 15.0, strategy="pd").as_dict()
    fresh = run_push(cached_robot("talos"), "pd", 15.0, "forward", settle_s=SETTLE_S, observe_s=OBSERVE_S).as_dict()
    for other in (again, fresh):
        assert {k: v for k, v in other.items() if k != "wall_time_s"} == {
            k: v for k, v in first.items() if k != "wall_time_s"
        }


def test_an_mpc_strategy_runs_a_trial_end_to_end():
    result = run_push(cached_robot("g1"), "ankle", 2.0, "forward", settle_s=0.3, observe_s=0.4,
                      simulation=simulation("g1"))  # fmt: skip
    assert result.strategy == "ankle" and result.sim_time_s == pytest.approx(0.8)
    assert math.isfinite(result.max_com_displacement_m) and result.k1_range[0] <= result.k1_range[1]


def test_directions_and_bad_arguments():
    assert [direction_degrees(d) for d in ("forward", "left", "backward", "right")] == [0.0, 90.0, 180.0, 270.0]
    assert direction_degrees("-45") == 315.0 and direction_degrees(400) == 40.0
    with pytest.raises(ValueError, match="unknown push direction 'up'"):
        direction_degrees("up")
    with pytest.raises(ValueError, match="impulse_ns"):
        push("talos", -1.0)
    with pytest.raises(ValueError, match="unknown strategy"):
        push("talos", 1.0, strategy="lqr")
    with pytest.raises(ValueError, match="simulation is of g1"):
        run_push(cached_robot("talos"), "pd", 1.0, "forward", simulation=simulation("g1"))


def test_support_margin_is_the_signed_distance_to_the_nearest_edge():
    square = np.array([[-0.1, -0.2], [0.1, -0.2], [0.1, 0.2], [-0.1, 0.2]])
    assert support_margin_m(square, np.array([0.0, 0.0])) == pytest.approx(0.1)
    assert support_margin_m(square, np.array([0.05, 0.19])) == pytest.approx(0.01)
    assert support_margin_m(square, np.array([0.13, 0.0])) == pytest.approx(-0.03)


def test_push_command_json_has_every_field():
    completed = subprocess.run(
        [sys.executable, "-m", "dipmpc.cli", "push", "talos", "--impulse", "10", "--direction", "right",
         "--strategy", "pd", "--settle", "0.3", "--observe", "1.0", "--json"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    out = json.loads(completed.stdout)
    for name, kind in ISSUE_6_FIELDS.items():
        assert isinstance(out[name], kind), name
    assert out["survived"] and out["direction_deg"] == 270.0 and out["impulse_ns"] == 10.0
    assert out["strategy"] == "pd" and out["arms_tied"] is False and out["failure"] is None
    for name in ("k1_range", "k2_range"):
        assert len(out[name]) == 2 and out[name][0] <= out[name][1]
    assert out["sim_time_s"] == pytest.approx(1.4)


@pytest.mark.parametrize(("name", "direction"), [("talos", "left"), ("g1", "right")])
def test_full_keeps_the_trailing_foot_planted_in_a_sideways_push(name, direction):
    # 0.6 x the analytic ankle bound: the CoP runs onto the leading foot and the trailing one unloads.
    robot = cached_robot(name)
    impulse_ns = 0.6 * ankle_bound_ns(push_geometry(robot, direction))
    held = push(name, impulse_ns, direction, "full", actuation="position")
    assert held.survived, held.failure
    # Without the foot hold the trailing leg's impedance drags its unloaded foot along with the pelvis.
    dragged = push(name, impulse_ns, direction, "full", actuation="position",
                   controller_options={"foot_hold_share": 0.0})  # fmt: skip
    assert dragged.stepped and "slid" in dragged.failure
    assert held.max_foot_slide_m < 0.8 * dragged.max_foot_slide_m


def test_torque_mode_holds_the_unloaded_sole_as_a_contact():
    # The same sideways push on TALOS under torque control: the soles are contact constraints of the QP, held by
    # their own acceleration law, so the unloading foot slides less than under the position-mode foot hold.
    impulse_ns = 0.6 * ankle_bound_ns(push_geometry(cached_robot("talos"), "left"))
    held = push("talos", impulse_ns, "left", "full", actuation="position")
    torqued = push("talos", impulse_ns, "left", "full", actuation="torque")
    assert torqued.survived, torqued.failure
    assert torqued.max_foot_slide_m < held.max_foot_slide_m
