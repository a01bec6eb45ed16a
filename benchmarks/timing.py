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
