"""Pushes that last: the controller expects a push it has seen for a while to go on, leans into it as far as the
static balance asks, and comes back when it stops; ``dipmpc push --force`` and ``dipmpc bench push --durations``."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc import cli
from dipmpc.bounds import ankle_bound_ns, push_geometry, static_push_limit_n
from dipmpc.controller import BalanceController
from dipmpc.push import run_push
from dipmpc.sim import ModelOptions, Simulation


def test_the_static_limit_is_a_long_pushs_ankle_bound_and_m_g_delta_over_h():
    robot = cached_robot("g1")
    height_m = float(robot.push_point(robot.q_standing)[2])
    for direction in ("forward", "backward", "left"):
        geometry = push_geometry(robot, direction, push_height_m=height_m)
        limit = static_push_limit_n(geometry)
        assert limit == pytest.approx(geometry.mass_kg * 9.81 * geometry.edge_distance_m / height_m)
        # A push that lasts long enough is as hard as a steady force: the ankle bound's mean force tends to it.
        assert ankle_bound_ns(geometry, 30.0) / 30.0 == pytest.approx(limit, rel=1e-6)
        assert ankle_bound_ns(geometry, 0.1) / 0.1 > 1.5 * limit


def test_a_push_seen_longer_than_an_impulse_is_planned_as_one_that_goes_on():
    robot = cached_robot("g1")
    controller = BalanceController(robot, "full")
    observer = controller.observer
    controller.dynamics.update(robot.q_standing, np.zeros(robot.model.nv))
    pendulum = controller.dynamics.pendulum_state()
    observer.force_n[:] = (20.0, 0.0, 0.0)
    observer.pushing = True
    observer.push_age_s = 0.04
    assert controller._observed_pushes(pendulum, *controller._observed_push())["sagittal"].ahead_s == pytest.approx(0.06)
    assert controller._com_target_now()[0] == controller._standing_com[0]
    observer.push_age_s = controller.lasting_after_s + 1.0
    assert math.isinf(controller._observed_pushes(pendulum, *controller._observed_push())["sagittal"].ahead_s)
    # Fully leant in: against the force, by F h / (m g) with h the push's height above the soles.
    height_m = controller._standing_com_height_m + observer.push_height_above_com_m()
    lean = controller._com_target_now()[0] - controller._standing_com[0]
    assert lean == pytest.approx(-20.0 * height_m / (robot.total_mass_kg * 9.81))
    # Halfway through the lean-in, half the lean; with no lean-in time, all of it at once.
    observer.push_age_s = controller.lasting_after_s + 0.5 * controller.lean_in_s
    assert controller._com_target_now()[0] - controller._standing_com[0] == pytest.approx(0.5 * lean)
    controller.lean_in_s = 0.0
    assert controller._com_target_now()[0] - controller._standing_com[0] == pytest.approx(lean)
    # A push larger than the support allows leans to the range's end, short of the heel.
    observer.force_n[:] = (1e4, 0.0, 0.0)
    target = controller._com_target_now()
    assert target[0] == pytest.approx(controller._standing_com[0] + controller._lean_range_m[0][0])
    heel_m = robot.support_polygon(robot.q_standing)[:, 0].min()
    assert heel_m < target[0] < controller._standing_com[0] - 0.5 * (controller._standing_com[0] - heel_m)
    # Sideways the CoM stays over the middle of the feet by default (``lateral_lean_share``).
    observer.force_n[:] = (0.0, 40.0, 0.0)
    assert controller._com_target_now()[1] == controller._standing_com[1]


def com_under_a_steady_push(robot, strategy, force_n, hold_s=2.0, release_s=1.5):
    """The CoM's mean displacement (2,) over the hold's last 0.3 s and at the trial's end, from where it stood before
    the push; the trial's result; the push point's height (m)."""
    before, during, heights, end = [], [], [], []
    settle_s = 0.5

    def on_tick(tick):
        if settle_s - 0.1 <= tick.time_s < settle_s:
            before.append(robot.com(tick.q)[:2])
        elif settle_s + hold_s - 0.3 <= tick.time_s < settle_s + hold_s:
            during.append(robot.com(tick.q)[:2])
            heights.append(tick.push_point_m[2])
        elif tick.time_s >= settle_s + hold_s + release_s - 0.1:
            end.append(robot.com(tick.q)[:2])

    result = run_push(robot, strategy, force_n * hold_s, "forward", hold_s, settle_s=settle_s, observe_s=release_s,
                      on_tick=on_tick)  # fmt: skip
    start = np.mean(before, axis=0)
    return np.mean(during, axis=0) - start, np.mean(end, axis=0) - start, result, float(np.mean(heights))


def test_full_leans_into_a_steady_push_and_comes_back_when_it_stops():
    robot = cached_robot("g1")
    limit = static_push_limit_n(push_geometry(robot, "forward", push_height_m=float(
        robot.push_point(robot.q_standing)[2])))  # fmt: skip
    force = 0.5 * limit
    held, after, result, height_m = com_under_a_steady_push(robot, "full", force)
    assert result.survived, result.failure
    static_lean = force * height_m / (robot.total_mass_kg * 9.81)
    assert -held[0] == pytest.approx(static_lean, rel=0.15)
    assert abs(held[1]) < 0.1 * static_lean
    assert np.linalg.norm(after) < 0.25 * static_lean
    # The stock whole-body QP holds its CoM where it stood and spends the CoP's margin instead.
    held_com, _, result_com, _ = com_under_a_steady_push(robot, "com", force)
    assert result_com.survived, result_com.failure
    assert abs(held_com[0]) < 0.1 * static_lean


def test_push_force_holds_it_for_the_observation_window():
    completed = subprocess.run(
        [sys.executable, "-m", "dipmpc.cli", "push", "g1", "--force", "8", "--strategy", "com", "--settle", "0.3",
         "--observe", "0.6", "--json"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    out = json.loads(completed.stdout)
    assert out["duration_s"] == pytest.approx(0.6) and out["impulse_ns"] == pytest.approx(4.8)
    assert out["force_n"] == pytest.approx(8.0) and out["survived"]
    assert out["sim_time_s"] == pytest.approx(0.9)


def test_push_takes_an_impulse_or_a_force_and_says_what_is_wrong(capsys):
    with pytest.raises(SystemExit) as both:
        cli.main(["push", "g1", "--impulse", "5", "--force", "10"])
    assert both.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["push", "g1"])
    assert "--impulse" in capsys.readouterr().err
    assert cli.main(["push", "g1", "--force", "-3"]) == 2
    assert "--force must be a non-negative force" in capsys.readouterr().err


def test_bench_push_durations_give_a_table_per_duration(tmp_path, monkeypatch, capsys):
    calls = []

    def fake_benchmark(robots, directions, strategies, duration_s, out_dir, **options):
        calls.append((duration_s, out_dir))
        (tmp_path / out_dir).mkdir(parents=True, exist_ok=True)
        (tmp_path / out_dir / "results.md").write_text(f"table of {duration_s:g} s\n")
        return {"timing": {"trials_run": 1, "trials_journaled": 0, "where": "here", "wall_time_s": 1.0}}

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("dipmpc.bench.push_recovery.run_push_benchmark", fake_benchmark)
    assert cli.main(["bench", "push", "--robots", "g1", "--durations", "0.1", "1", "--out", "runs"]) == 0
    assert calls == [(0.1, "runs/0.1s"), (1.0, "runs/1s")]
    printed = capsys.readouterr().out
    assert "table of 0.1 s" in printed and "table of 1 s" in printed
    calls.clear()
    assert cli.main(["bench", "push", "--robots", "g1", "--duration", "0.3", "--out", "one"]) == 0
    assert calls == [(0.3, "one")]
    assert cli.main(["bench", "push", "--robots", "g1", "--durations", "1", "1"]) == 2
    assert "repeats a duration" in capsys.readouterr().err


def test_the_no_slip_solver_stops_a_steadily_pushed_sole_creeping():
    robot = cached_robot("g1")
    slides = {}
    for iterations in (0, 5):
        simulation = Simulation(robot, options=ModelOptions(noslip_iterations=iterations))
        assert simulation.model.opt.noslip_iterations == iterations
        result = run_push(robot, "com", 38.0, "left", 1.0, settle_s=0.3, observe_s=0.0, simulation=simulation)
        slides[iterations] = result.max_foot_slide_m
    # MuJoCo's soft friction lets a sole under a steady tenth of its friction creep by millimetres a second.
    assert slides[0] > 1e-3 and slides[5] < 0.2e-3
    with pytest.raises(ValueError, match="noslip_iterations"):
        ModelOptions(noslip_iterations=-1)


def test_the_steady_push_bisection_finds_the_largest_force_to_its_resolution(benchmarks_importable):
    import types

    import sustained_push
    from tqdm import tqdm

    class Pool:  # runs the trial function on a threshold instead of a simulation
        def __init__(self, threshold_n):
            self.threshold_n, self.forces = threshold_n, []

        def submit(self, function, name, strategy, direction, force_n, *rest):
            self.forces.append(force_n)
            row = {"force_n": force_n, "survived": force_n <= self.threshold_n, "failure": None,
                   "lean_share": 0.9}  # fmt: skip
            return types.SimpleNamespace(result=lambda: row)

    args = types.SimpleNamespace(hold=3.0, release=1.0, settle=1.0, noslip_iterations=5)
    for threshold in (10.0, 75.0, 93.0, 140.0):
        pool = Pool(threshold)
        row = sustained_push.bisect_cell(pool, "g1", "full", "forward", 100.0, args, tqdm(disable=True))
        assert pool.forces[0] == pytest.approx(80.0)  # the target force first
        assert row["largest_force_n"] <= threshold < row["largest_force_n"] + 2.5 + 1e-9 or threshold >= 150.0
        assert row["ratio"] == pytest.approx(row["largest_force_n"] / 100.0)
        assert row["at_target"]["force_n"] == pytest.approx(80.0)
        assert all(t["survived"] == (t["force_n"] <= threshold) for t in row["trials"])
