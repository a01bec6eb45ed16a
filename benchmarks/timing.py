"""Shared timing helpers of the benchmark scripts: medians of repeated batches, quoted as ratios."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np


def time_calls(function: Callable[[], object], calls: int = 2000, repeats: int = 7, warmup: int = 200) -> dict:
    """Per-call time of ``function`` in µs: median and spread over ``repeats`` batches, p99 over single calls."""
    for _ in range(warmup):
        function()
    batch_means = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        batch_means.append((time.perf_counter() - start) / calls * 1e6)
    singles = np.empty(calls)
    for index in range(calls):
        start = time.perf_counter()
        function()
        singles[index] = time.perf_counter() - start
    return {
        "median_us": float(np.median(batch_means)),
        "min_us": float(np.min(batch_means)),
        "max_us": float(np.max(batch_means)),
        "p99_us": float(np.percentile(singles, 99) * 1e6),
    }


def time_interleaved(functions: dict, calls: int, repeats: int, warmup: int = 200) -> dict:
    """Per-call times (µs) of several functions, their batches interleaved so that all see the same machine load.

    Returns, per function: the median and spread of the batch means, the p99 of single calls (also interleaved),
    and the batch means themselves, for ratios taken within one repeat.
    """
    for function in functions.values():
        for _ in range(warmup):
            function()
    batches = {name: [] for name in functions}
    singles = {name: [] for name in functions}
    for _ in range(repeats):
        for name, function in functions.items():
            start = time.perf_counter()
            for _ in range(calls):
                function()
            batches[name].append((time.perf_counter() - start) / calls * 1e6)
            for _ in range(calls // 5):
                start = time.perf_counter()
                function()
                singles[name].append((time.perf_counter() - start) * 1e6)
    return {
        name: {
            "median_us": float(np.median(batches[name])),
            "min_us": float(np.min(batches[name])),
            "max_us": float(np.max(batches[name])),
            "p99_us": float(np.percentile(singles[name], 99)),
            "batches_us": batches[name],
        }
        for name in functions
    }
