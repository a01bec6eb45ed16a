"""QP back-ends for the condensed balance problem: a warm-started ProxQP workspace, or any qpsolvers solver."""

from __future__ import annotations

import numpy as np

from .problem import _INFINITY, CondensedProblem

BACKENDS = ("proxsuite", "proxsuite-cold", "daqp", "quadprog", "osqp")
# Absolute accuracy of the QP (row units: N m for the CoP and torque rows, rad or k for the reach rows).
_TOLERANCE = 1e-5
# ProxQP's caps of outer iterations, and of inner ones per outer (see ProxsuiteBackend).
_MAX_ITERATIONS = 150
_MAX_INNER_ITERATIONS = 20
# The cap of outer iterations of a warm-started solve, after which it starts over cold. Measured on TALOS and G1
# pushed under full (0.5-1.05 of the ankle bound, 2000 solves): a warm start that converges takes at most 22 outer
# iterations (99 % within 14); one that stalls ran all 150 (1 000-3 000 inner iterations, up to 45 ms on the tick)
# before its cold retry took its usual 20-60.
_MAX_WARM_ITERATIONS = 40


class ProxsuiteBackend:
    """A ProxQP dense workspace set up once; each tick updates the vectors only and solves.

    ``warm_start`` starts each solve from the previous solution; otherwise from zero (the cold baseline).
    """

    def __init__(self, problem: CondensedProblem, warm_start: bool = True):
        import proxsuite

        self._proxqp = proxsuite.proxqp
        self.problem = problem
        n, m = problem.n_variables, problem.constraints.shape[0]
        # The primal-dual factorisation is the faster one here (measured: 66 µs against 106 µs for the primal
        # one on the full strategy's 43 x 142 problem).
        self.qp = proxsuite.proxqp.dense.QP(n, 0, m, True, dense_backend=proxsuite.proxqp.dense.DenseBackend.PrimalDualLDLT)
        settings = self.qp.settings
        settings.eps_abs = _TOLERANCE
        settings.eps_rel = 0.0
        # A tick must end in bounded time: ProxQP's default caps let a hard instance (a robot already falling, its
        # state far outside every constraint) run for seconds; a normal tick takes 5 to 60 iterations. A warm start
        # has a cap of its own, lower: one that stalls starts over cold (_start_cold).
        settings.max_iter = _MAX_WARM_ITERATIONS if warm_start else _MAX_ITERATIONS
        settings.max_iter_in = _MAX_INNER_ITERATIONS
        # The slacks make every instance feasible, so an infeasibility verdict is a false alarm (it happens
        # when warm-starting from a plan with other active constraints): turn the detection off.
        settings.eps_primal_inf = 1e-12
        settings.eps_dual_inf = 1e-12
        settings.initial_guess = (
            proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if warm_start
            else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        )
        self.warm_start = warm_start
        self._initialised = False

    def solve(self, gradient: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        problem = self.problem
        if not self._initialised:
            self.qp.init(problem.hessian, gradient, None, None, constraints, lower, upper,
                         problem.variable_lower, problem.variable_upper)  # fmt: skip
            self._initialised = True
        else:
            self.qp.update(g=gradient, C=constraints, l=lower, u=upper)
        self.qp.solve()
        info = self.qp.results.info
        solved = info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
        iterations = int(info.iter)
        if not solved and self.warm_start:
            # A warm start from a plan whose active set the state has left (a push that just stopped) can stall
            # ProxQP for thousands of iterations where a start from nothing takes tens (measured: 3539 against
            # 58): start this tick over, cold.
            self._start_cold(gradient, constraints, lower, upper)
            info = self.qp.results.info
            solved = info.status == self._proxqp.QPSolverOutput.PROXQP_SOLVED
            iterations += int(info.iter)
        return (self.qp.results.x.copy() if solved else None), iterations

    def _start_cold(self, gradient, constraints, lower, upper) -> None:
        problem, settings = self.problem, self.qp.settings
        warm, warm_cap = settings.initial_guess, settings.max_iter
        settings.initial_guess = self._proxqp.InitialGuess.NO_INITIAL_GUESS
        settings.max_iter = _MAX_ITERATIONS
        self.qp.init(problem.hessian, gradient, None, None, constraints, lower, upper,
                     problem.variable_lower, problem.variable_upper)  # fmt: skip
        self.qp.solve()
        settings.initial_guess, settings.max_iter = warm, warm_cap


class QpsolversBackend:
    """The same QP through :func:`qpsolvers.solve_qp`, as one-sided rows ``G x <= h`` (slack signs included)."""

    def __init__(self, problem: CondensedProblem, solver: str):
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise ValueError(
                f"QP solver {solver!r} is not installed (available: {', '.join(qpsolvers.available_solvers)}); "
                "pip install -e .[bench] installs daqp, quadprog and osqp"
            )
        self._solve_qp = qpsolvers.solve_qp
        self.solver = solver
        self.problem = problem
        self._upper_rows = np.flatnonzero(problem.upper_constant < 0.5 * _INFINITY)
        self._lower_rows = np.flatnonzero(problem.lower_constant > -0.5 * _INFINITY)
        bounded = np.flatnonzero(problem.variable_lower > -0.5 * _INFINITY)
        self._bound_limits = -problem.variable_lower[bounded]
        self._bound_rows = -np.eye(problem.n_variables)[bounded]

    def solve(self, gradient: np.ndarray, constraints: np.ndarray, lower: np.ndarray, upper: np.ndarray):
        inequalities = np.vstack([constraints[self._upper_rows], -constraints[self._lower_rows], self._bound_rows])
        h = np.concatenate([upper[self._upper_rows], -lower[self._lower_rows], self._bound_limits])
        # OSQP stops at its iteration cap unless given a relative tolerance too (then it polishes to the solution).
        options = (
            {"eps_abs": _TOLERANCE, "eps_rel": _TOLERANCE, "max_iter": 20000, "polishing": True}
            if self.solver == "osqp" else {}
        )  # fmt: skip
        x = self._solve_qp(self.problem.hessian, gradient, inequalities, h, solver=self.solver, **options)
        return x, 0


def make_backend(problem: CondensedProblem, name: str):
    if name == "proxsuite":
        return ProxsuiteBackend(problem, warm_start=True)
    if name == "proxsuite-cold":
        return ProxsuiteBackend(problem, warm_start=False)
    if name in BACKENDS:
        return QpsolversBackend(problem, name)
    raise ValueError(f"unknown QP backend {name!r}: use one of {', '.join(BACKENDS)}")
