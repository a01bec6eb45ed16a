"""Running many :class:`~dipmpc.bench.search.ImpulseSearch` at once on a pool of workers.

Each search is sequential (its next impulse depends on the last outcome), so the parallelism is across searches:
every unfinished search has one trial in flight. Any :class:`concurrent.futures.Executor` runs the trials: a local
process pool, a Dask cluster (``distributed.Client.get_executor()``), or threads in tests. Trials found in the
journal are not run again, and every finished trial is journaled at once, so an interrupted sweep resumes where it
stopped; since each search only sees its own outcomes, the answers do not depend on the order trials finish in.
"""

from __future__ import annotations

import sys
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import dataclass, field
from typing import Any, Callable, Hashable, Mapping

from .journal import TrialJournal
from .search import ImpulseSearch


@dataclass
class SweepStats:
    """How many trials a sweep ran and how many it took from the journal."""

    run: int = 0
    reused: int = 0
    trials: dict[Hashable, dict[float, dict]] = field(default_factory=dict)


def run_searches(
    searches: Mapping[Hashable, ImpulseSearch],
    make_spec: Callable[[Hashable, float], Any],
    trial: Callable[[Any], dict],
    executor: Executor,
    journal: TrialJournal | None = None,
    progress: bool = True,
    description: str = "J_max",
) -> SweepStats:
    """Drive every search to its end; return the results of all its trials, by search and impulse (N s).

    Args:
        searches: The searches, by cell.
        make_spec: The trial specification (a picklable dataclass) of a cell at an impulse (N s).
        trial: Runs a specification and returns its result, a dict of JSON values with a boolean ``survived``;
            it must be picklable for a process pool or a cluster (a module-level function).
        executor: Where trials run.
        journal: Where finished trials are recorded and looked up; none kept when ``None``.
        progress: Show a progress bar over the cells on stderr.
    """
    from tqdm import tqdm

    stats = SweepStats(trials={cell: {} for cell in searches})
    pending: dict[Future, tuple[Hashable, float, Any]] = {}
    bar = tqdm(total=len(searches), desc=description, unit="cell", file=sys.stderr, disable=not progress)

    def advance(cell: Hashable) -> None:
        """Submit the cell's next trial, taking journaled ones as they come."""
        search = searches[cell]
        while (impulse_ns := search.next_impulse_ns()) is not None:
            spec = make_spec(cell, impulse_ns)
            result = journal.get(spec) if journal is not None else None
            if result is None:
                pending[executor.submit(trial, spec)] = (cell, impulse_ns, spec)
                return
            stats.reused += 1
            stats.trials[cell][impulse_ns] = result
            search.record(impulse_ns, result["survived"])
        bar.update(1)

    try:
        for cell in searches:
            advance(cell)
        while pending:
            bar.set_postfix(trials=stats.run, journaled=stats.reused, running=len(pending), refresh=False)
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            errors = []
            for future in finished:
                cell, impulse_ns, spec = pending.pop(future)
                try:
                    result = future.result()
                except Exception as error:
                    error.add_note(f"in the trial {spec}")
                    errors.append(error)
                    continue
                # Journaled even when another trial of the batch failed: a rerun must not redo it.
                if journal is not None:
                    journal.add(spec, result)
                stats.run += 1
                stats.trials[cell][impulse_ns] = result
                searches[cell].record(impulse_ns, result["survived"])
                if not errors:
                    advance(cell)
            if errors:
                raise errors[0]
    finally:
        for future in pending:
            future.cancel()
        bar.close()
    return stats
