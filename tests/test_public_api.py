"""The public contract (README.md, docs/) is reachable from the package's top level, as the README uses it."""

import numpy as np
from conftest import cached_robot

import dipmpc


def test_the_mpc_and_the_controller_are_top_level_names_with_the_documented_arguments():
    robot = cached_robot("talos")
    limits = {plane: dipmpc.planar_limits(robot, plane) for plane in dipmpc.PLANES}
    mpc = dipmpc.BalanceMPC(robot.pendulum_parameters, strategy="hip", horizon_s=0.5, dt_s=0.1, limits=limits)
    q = robot.q_standing.copy()
    q[7:] += 0.02  # every joint a little off the standing posture
    state = robot.pendulum_state(q)
    plan = mpc.solve(state)
    assert isinstance(plan, dipmpc.Plan) and plan.status in dipmpc.PlanStatus.ORDER
    sagittal = plan.sagittal
    assert sagittal.q.shape == (6, 4) and sagittal.inputs.shape == (5, 4) and sagittal.cop_m.shape == (5,)
    q_ref, _ = sagittal.reference(0.0)
    assert np.allclose(q_ref[:2], state.sagittal.q[:2], atol=1e-12)  # the plan starts from the leans it was given
    assert plan.solve_time_s > 0.0 and set(plan.slack) == set(dipmpc.PLANES)

    controller = dipmpc.BalanceController(robot, strategy="ankle", arms_tied=True)
    command = controller.step(robot.q_standing, np.zeros(robot.model.nv))
    assert isinstance(command, dipmpc.Command) and command.status.ok
    assert command.q_ref.shape == (robot.model.nv - 6,) and np.all(np.isfinite(command.tau_ff))
