"""Background planning: the MPC in a worker process, its plans taken a fixed number of ticks late and used shifted
to their age; the same plans as inline, a safe tick when the worker fails or dies."""

import os
import pickle
import time

import numpy as np
import pytest
from conftest import cached_robot

from dipmpc import planning
from dipmpc.controller import BalanceController
from dipmpc.mpc import CONFIGURATIONS, BalanceMPC, ObservedPush, Plan
from dipmpc.planning import ArrayPacker, ArrayUnpacker
from dipmpc.sim import Simulation

MPC_EVERY = 10


def recorded_states(robot, ticks: int, push_n=(60.0, 0.0, 0.0)):
    """``(q, v)`` of a pushed robot under an inline controller, to feed other controllers the same states."""
    simulation = Simulation(robot)
    with BalanceController(robot, "full", planning="inline") as controller:
        simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
        simulation.reset()
        simulation.push(np.asarray(push_n), 0.1)
        states = []
        for _ in range(ticks):
            states.append((simulation.q.copy(), simulation.v.copy()))
            command = controller.step(simulation.q, simulation.v)
            simulation.step(command.tau_ff, command.q_ref, command.v_ref)
    return states


@pytest.mark.parametrize("actuation", ["torque", "position"])
def test_background_plans_are_the_inline_plans_taken_late(actuation):
    robot = cached_robot("talos")
    states = recorded_states(robot, 3 * MPC_EVERY + 5)
    latency = 3
    inline = BalanceController(robot, "full", actuation=actuation, planning="inline")
    with BalanceController(robot, "full", actuation=actuation, planning="background",
                           plan_latency_ticks=latency) as background:  # fmt: skip
        inline_plans, taken = [], []
        previous = None
        for tick, (q, v) in enumerate(states):
            inline_command = inline.step(q, v)
            command = background.step(q, v)
            assert command.status.ok, command.status
            if tick % MPC_EVERY == 0:
                inline_plans.append(inline_command.plan)
            if command.plan is not previous:
                taken.append((tick, command))
            previous = command.plan
    # The first plan is waited for; each later one is taken `latency` ticks after the state it was made from.
    assert [tick for tick, _ in taken] == [0] + [k * MPC_EVERY + latency for k in range(1, 4)]
    for (tick, command), expected in zip(taken, inline_plans):
        assert command.plan_age_s == pytest.approx((tick % MPC_EVERY) * 1e-3)
        for plane in ("sagittal", "frontal"):
            np.testing.assert_allclose(command.plan.planes[plane].q, expected.planes[plane].q, atol=1e-9)
            np.testing.assert_allclose(command.plan.planes[plane].ddq, expected.planes[plane].ddq, atol=1e-7)
            assert command.plan.planes[plane].status == expected.planes[plane].status


def test_a_plan_is_used_at_its_age_until_the_next_is_taken():
    robot = cached_robot("g1")
    with BalanceController(robot, "full", planning="background", plan_latency_ticks=4) as controller:
        q, v = robot.q_standing, np.zeros(robot.model.nv)
        ages = [controller.step(q, v).plan_age_s for _ in range(3 * MPC_EVERY)]
    ticks = np.round(np.array(ages) * 1e3).astype(int)
    # The first plan from tick 0 serves until tick 13, when the plan made at tick 10 arrives 4 ticks old.
    assert list(ticks[:16]) == list(range(14)) + [4, 5]
    assert ticks.max() == MPC_EVERY + 4 - 1


def test_torque_actuation_plans_in_the_background_by_default_and_position_actuation_inline():
    robot = cached_robot("g1")
    with BalanceController(robot, "full") as torque, BalanceController(robot, "full", actuation="position") as position:
        assert (torque.planning, torque.plan_latency_ticks) == ("background", 3)
        assert (position.planning, position.plan_latency_ticks) == ("inline", 0)
    assert BalanceController(robot, "com").planning == "inline"  # nothing to plan


def test_background_planning_recovers_from_a_push_as_inline_does():
    robot = cached_robot("talos")
    simulation = Simulation(robot)
    outcomes = {}
    for where in ("inline", "background"):
        with BalanceController(robot, "full", planning=where) as controller:
            simulation.set_joint_gains(controller.stiffness_nm_rad, controller.damping_nms_rad)
            simulation.reset()
            start = robot.com(robot.q_standing)
            largest = 0.0
            for tick in range(2500):
                if tick == 500:
                    simulation.anchor_feet()
                    simulation.push(np.array([200.0, 0.0, 0.0]), 0.1)
                command = controller.step(simulation.q, simulation.v)
                simulation.step(command.tau_ff, command.q_ref, command.v_ref)
                largest = max(largest, abs(robot.com(simulation.q)[0] - start[0]))
        outcomes[where] = (simulation.fallen or simulation.stepped, largest)
    assert not outcomes["inline"][0] and not outcomes["background"][0]
    # Plans 5 ticks late move the CoM by about as much as plans used at once.
    assert outcomes["background"][1] == pytest.approx(outcomes["inline"][1], rel=0.2)


def misbehave_in_the_workers_second_plan(monkeypatch, action) -> None:
    """Make the second plan of every worker process forked from now on run ``action`` first (the worker is a fork:
    it plans with the class as it is when the controller is built; this process plans as before)."""
    parent = os.getpid()
    calls = {"count": 0}
    make_plan = BalanceController._make_plan

    def patched(self, *arguments):
        if os.getpid() != parent:
            calls["count"] += 1
            if calls["count"] == 2:
                action()
        return make_plan(self, *arguments)

    monkeypatch.setattr(BalanceController, "_make_plan", patched)


def test_a_failing_plan_holds_that_tick_and_the_next_plan_goes_on(monkeypatch):
    robot = cached_robot("g1")

    def fail():
        raise ValueError("a plan that cannot be made")

    misbehave_in_the_workers_second_plan(monkeypatch, fail)
    with BalanceController(robot, "full", planning="background", plan_latency_ticks=2) as controller:
        q, v = robot.q_standing, np.zeros(robot.model.nv)
        commands = [controller.step(q, v) for _ in range(3 * MPC_EVERY)]
    failed = [tick for tick, command in enumerate(commands) if not command.status.ok]
    assert failed == [MPC_EVERY + 2]
    assert "a plan that cannot be made" in commands[MPC_EVERY + 2].status.message
    for command in commands:
        assert np.isfinite(command.tau_ff).all() and np.isfinite(command.q_ref).all()
    # The plan after the failed one is taken as usual.
    assert commands[2 * MPC_EVERY + 2].plan is not commands[2 * MPC_EVERY + 1].plan
    assert commands[-1].status.ok


def test_a_worker_that_dies_leaves_the_controller_planning_inline():
    robot = cached_robot("g1")
    controller = BalanceController(robot, "full", planning="background")
    q, v = robot.q_standing, np.zeros(robot.model.nv)
    for _ in range(3):
        controller.step(q, v)
    process = controller._planner._process
    process.kill()
    process.join(timeout=5.0)
    with pytest.warns(RuntimeWarning, match="planning process stopped"):
        commands = [controller.step(q, v) for _ in range(2 * MPC_EVERY)]
    assert controller.planning == "inline"
    assert all(np.isfinite(command.tau_ff).all() for command in commands)
    assert commands[-1].status.ok


def test_close_ends_the_worker_and_the_controller_goes_on_inline():
    robot = cached_robot("g1")
    controller = BalanceController(robot, "full", planning="background")
    q, v = robot.q_standing, np.zeros(robot.model.nv)
    controller.step(q, v)
    process = controller._planner._process
    controller.close()
    assert not process.is_alive()
    assert controller.step(q, v).status.ok
    assert controller.planning == "inline"


def test_reset_drops_a_pending_plan_and_starts_the_worker_over():
    robot = cached_robot("g1")
    with BalanceController(robot, "full", planning="background", plan_latency_ticks=5) as controller:
        q, v = robot.q_standing, np.zeros(robot.model.nv)
        for _ in range(MPC_EVERY + 2):  # a plan is pending
            controller.step(q, v)
        controller.reset()
        commands = [controller.step(q, v) for _ in range(MPC_EVERY + 6)]
    assert all(command.status.ok for command in commands)
    assert commands[0].plan_age_s == 0.0  # the first plan after a reset is waited for


@pytest.mark.parametrize(
    "options, message",
    [
        ({"planning": "threaded"}, "unknown planning"),
        ({"planning": "background", "plan_latency_ticks": 0}, "plan_latency_ticks must be 1 to mpc_every"),
        ({"planning": "background", "plan_latency_ticks": MPC_EVERY + 1}, "plan_latency_ticks must be 1 to"),
        ({"planning": "inline", "plan_latency_ticks": 3}, "plan_latency_ticks is for planning='background'"),
        ({"actuation": "position", "plan_latency_ticks": 3}, "plan_latency_ticks is for planning='background'"),
    ],
)
def test_bad_planning_options_are_named(options, message):
    with pytest.raises(ValueError, match=message):
        BalanceController(cached_robot("g1"), "full", **options)


def test_packed_arrays_come_back_with_their_shapes():
    buffer = np.zeros(64)
    packer = ArrayPacker(buffer)
    arrays = [np.arange(6.0).reshape(2, 3), np.array([1.5]), np.arange(24.0).reshape(2, 3, 4)]
    indices = [packer.put(array) for array in arrays]
    unpacker = ArrayUnpacker(packer.shapes, buffer[:packer.size].copy())
    for index, array in zip(indices, arrays):
        np.testing.assert_array_equal(unpacker.get(index), array)
    with pytest.raises(ValueError, match="do not fit"):
        packer.put(np.zeros(64))


def test_a_stalled_worker_is_given_up_and_the_controller_plans_inline(monkeypatch):
    robot = cached_robot("g1")
    misbehave_in_the_workers_second_plan(monkeypatch, lambda: time.sleep(30.0))
    controller = BalanceController(robot, "full", planning="background", plan_latency_ticks=2)
    controller._planner.stall_timeout_s = 0.3
    process = controller._planner._process
    q, v = robot.q_standing, np.zeros(robot.model.nv)
    with pytest.warns(RuntimeWarning, match="did not answer within 0.3 s"):
        commands = [controller.step(q, v) for _ in range(2 * MPC_EVERY)]
    process.join(timeout=5.0)
    assert not process.is_alive()
    assert controller.planning == "inline"
    assert all(command.status.ok for command in commands)


def test_background_planning_refuses_an_openmp_that_a_fork_would_hang_in():
    library = planning._loaded_libgomp()
    if library is None:
        pytest.skip("no GNU OpenMP loaded in this process")
    assert library.omp_get_max_threads() == 1  # set so when dipmpc was imported
    library.omp_set_num_threads(2)
    try:
        with pytest.raises(RuntimeError, match="OMP_NUM_THREADS=1"):
            planning._check_openmp_forks()
    finally:
        library.omp_set_num_threads(1)


@pytest.mark.parametrize("configuration", ["standing", "nonlinear"])
def test_a_packed_plan_comes_back_whole(configuration):
    robot = cached_robot("talos")
    mpc = BalanceMPC.for_robot(robot, "full", **CONFIGURATIONS[configuration])
    state = robot.pendulum_state(robot.q_standing, np.full(robot.model.nv, 0.05))
    pushes = {"sagittal": ObservedPush(80.0, 1.2, 0.05), "frontal": ObservedPush(-20.0, 1.2, 0.05)}
    plan = mpc.solve(state, pushes)
    buffer = np.zeros(1 << 16)
    packer = ArrayPacker(buffer)
    header = pickle.loads(pickle.dumps(planning.pack_plan(plan, mpc.mpcs, packer)))
    again = planning.unpack_plan(header, mpc.mpcs, Plan, ArrayUnpacker(packer.shapes, buffer[:packer.size].copy()))
    assert again.status == plan.status and list(again.planes) == list(plan.planes)
    for plane in ("sagittal", "frontal"):
        before, after = plan.planes[plane], again.planes[plane]
        assert type(after) is type(before)
        assert (after.status, after.iterations, after.slack, after.solve_time_s) == (
            before.status, before.iterations, before.slack, before.solve_time_s)
        assert type(after.iterations) is int
        np.testing.assert_array_equal(after.q, before.q)
        np.testing.assert_array_equal(after.cop_m, before.cop_m)


class _Numbers(planning.PlanCodec):
    """Requests and answers of one number each, for a planner that is not a controller's."""

    request_size = 1

    def write_request(self, arguments, floats) -> None:
        floats[0] = arguments[0]

    def read_request(self, floats) -> tuple:
        return (float(floats[0]),)

    def pack(self, answer, arrays):
        return answer

    def unpack(self, values, arrays):
        return values


def test_a_worker_warms_up_before_its_first_request_and_a_failing_warm_up_only_warns():
    warmed_in = []

    def warm_up():
        warmed_in.append(os.getpid())

    planner = planning.BackgroundPlanner(lambda x: (2.0 * x, list(warmed_in)), lambda: None, _Numbers(), 1, warm_up)
    planner.request(1.5)
    answer, worker_saw = planner.collect()
    planner.close()
    assert answer == 3.0 and len(worker_saw) == 1 and worker_saw[0] != os.getpid()
    assert warmed_in == []  # it ran in the worker, not here

    def failing_warm_up():
        raise RuntimeError("no warm-up")

    planner = planning.BackgroundPlanner(lambda x: (x, []), lambda: None, _Numbers(), 1, failing_warm_up)
    planner.request(4.0)
    assert planner.collect() == (4.0, [])
    planner.close()
