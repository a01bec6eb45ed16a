"""Benchmarks of the controller in simulation: the push-recovery J_max (``dipmpc bench push``, ``docs/protocol.md``).

- :mod:`~dipmpc.bench.search`: the bisection for J_max of one cell, a state machine blind to how trials run;
- :mod:`~dipmpc.bench.sweep`: many searches at once on any :class:`concurrent.futures.Executor`, with a journal;
- :mod:`~dipmpc.bench.journal`: the finished trials, keyed by everything that decides them (resuming);
- :mod:`~dipmpc.bench.push_recovery`: the benchmark itself, its trials (:func:`dipmpc.push.run_push`) and workers;
- :mod:`~dipmpc.bench.template_push`: J_max on the template pendulum beside its offline optimum and the bounds;
- :mod:`~dipmpc.bench.references`: each cell's bounds and template J_max for the push the trials give;
- :mod:`~dipmpc.bench.report`: ``results.json``, ``results.md`` and ``j_max.png``.
"""

from .journal import TrialJournal
from .push_recovery import STRATEGY_CELLS, PushCell, PushTrialSpec, run_push_benchmark, run_trial
from .search import ImpulseSearch
from .sweep import SweepStats, run_searches

__all__ = [
    "STRATEGY_CELLS",
    "ImpulseSearch",
    "PushCell",
    "PushTrialSpec",
    "SweepStats",
    "TrialJournal",
    "run_push_benchmark",
    "run_searches",
    "run_trial",
]
