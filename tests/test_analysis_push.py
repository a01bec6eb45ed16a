"""The paper's indicators on a simulated push (``docs/analysis.md``): from the trial's own configurations, arms free
and tied."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc.analysis import configuration_indicators, pearson_rho
from dipmpc.analysis.push import PUSH_ARMS, SAMPLE_PERIOD_S, format_push_table, push_motion, push_row
from dipmpc.sim import Simulation

# A short protocol (1.6 s simulated per trial); the analysis' own is docs/protocol.md's 1 s + 0.1 s + 4 s.
SETTLE_S, PUSH_S, OBSERVE_S = 0.5, 0.1, 1.0
IMPULSE_NS = 15.0


@pytest.fixture(scope="module")
def motions():
    robot = cached_robot("talos")
    simulation = Simulation(robot)
    return {
        arms: push_motion(robot, "full", IMPULSE_NS, "forward", arms, duration_s=PUSH_S, settle_s=SETTLE_S,
                          observe_s=OBSERVE_S, simulation=simulation)
        for arms in PUSH_ARMS
    }  # fmt: skip


@pytest.mark.parametrize("arms", PUSH_ARMS)
def test_indicators_come_from_the_trials_own_configurations(motions, arms):
    robot, motion = cached_robot("talos"), motions[arms]
    assert motion.result.survived and motion.result.arms_tied == (arms == "tied")
    # Every 10 ms from the push's first tick to the end of the trial.
    assert motion.time_s[0] == pytest.approx(SETTLE_S)
    assert np.diff(motion.time_s) == pytest.approx(SAMPLE_PERIOD_S)
    assert motion.time_s.size == round((PUSH_S + OBSERVE_S) / SAMPLE_PERIOD_S)
    # The samples are the trial's: they reach the CoM displacement the trial measured at every 1 ms tick.
    com_xy = np.array([robot.com(q)[:2] for q in motion.configurations])
    displacement = np.linalg.norm(com_xy - com_xy[0], axis=1).max()
    assert displacement == pytest.approx(motion.result.max_com_displacement_m, abs=1e-3)
    for indicators, coordinate in ((motion.horizontal, "x"), (motion.vertical, "z")):
        assert indicators.coordinate == coordinate and indicators.pendulum.plane == "sagittal"
        assert indicators.rho == pytest.approx(pearson_rho(indicators.lower_m, indicators.upper_m), abs=1e-12)
        again = configuration_indicators(robot, motion.time_s, motion.configurations, coordinate=coordinate)
        assert indicators.rho == again.rho
        np.testing.assert_array_equal(indicators.upper_m, again.upper_m)
    # Along the push the CoMs move by centimetres, vertically by about a millimetre.
    assert np.ptp(motion.horizontal.upper_m) > 0.01 > np.ptp(motion.vertical.upper_m)


def test_tied_arms_stay_at_their_standing_angles_and_free_arms_move(motions):
    free, tied = motions["free"], motions["tied"]
    assert free.arm_deviation_rad.shape == tied.arm_reference_deviation_rad.shape == (free.time_s.size, 16)
    # Tied: the controller commands the standing angles throughout; the servos give under the push, by less than
    # a degree.
    np.testing.assert_array_equal(tied.arm_reference_deviation_rad, 0.0)
    assert tied.arm_reference_motion_deg == 0.0 and 0.0 < tied.arm_motion_deg < 1.0
    # Free: the controller moves the arms, by a few degrees (7° at this push: the torque QP swings them to stop the
    # CoM), more than the tied ones give.
    assert free.arm_reference_motion_deg > 0.1 > tied.arm_reference_motion_deg
    assert tied.arm_motion_deg < free.arm_motion_deg < 10.0


def test_rows_and_table(motions):
    rows = [push_row(motions[arms]) for arms in PUSH_ARMS]
    for row, arms in zip(rows, PUSH_ARMS):
        assert row["arms"] == arms and row["robot"] == "talos" and row["strategy"] == "full"
        assert row["rho"] == motions[arms].horizontal.rho and row["rho_vertical"] == motions[arms].vertical.rho
        assert row["coordinate"] == "x" and row["k1_range"][0] <= row["k1_range"][1]
        json.dumps(row)
    table = format_push_table(rows)
    assert "15 N s forward push" in table and "rho x" in table and "rho z" in table
    assert [line.split()[0] for line in table.splitlines()[-2:]] == list(PUSH_ARMS)


def test_bad_arms_are_refused():
    with pytest.raises(ValueError, match="arms must be one of free, tied"):
        push_motion(cached_robot("talos"), arms="loose")


def test_cli_analyze_push_prints_json_rows():
    result = subprocess.run(
        [sys.executable, "-m", "dipmpc.cli", "analyze", "--push", "talos", "--arms", "tied", "--impulse", "10",
         "--strategy", "pd", "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (row,) = json.loads(result.stdout)
    assert row["arms"] == "tied" and row["strategy"] == "pd" and row["impulse_ns"] == 10.0 and row["survived"]
    assert math.isfinite(row["rho"]) and row["arm_reference_motion_deg"] == 0.0
    result = subprocess.run([sys.executable, "-m", "dipmpc.cli", "analyze"], capture_output=True, text=True)
    assert result.returncode == 2 and "--push ROBOT" in result.stderr and "Traceback" not in result.stderr
