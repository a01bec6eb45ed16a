"""The benchmark scripts' own arithmetic, on made-up runs: what their tables say follows from the ticks given."""

import numpy as np
import pytest


def test_tick_timing_counts_every_tick_against_its_deadlines(benchmarks_importable):
    import tick_timing

    # 1000 ticks: 900 of 400 µs, 99 planning ticks of 1500 µs, one of 2500 µs.
    step_s = np.full(1000, 400e-6)
    planned = np.zeros(1000, dtype=bool)
    planned[::10] = True
    step_s[planned] = 1500e-6
    step_s[0] = 2500e-6
    run = {"step_s": step_s, "sim_s": np.full(1000, 100e-6), "planned": planned, "wall_s": 2.0, "simulated_s": 1.0,
           "yardstick_us": 25.0}  # fmt: skip
    summary = tick_timing.summarise(run)
    assert summary["all_median_us"] == pytest.approx(400.0)
    assert summary["all_max_us"] == pytest.approx(2500.0)
    assert summary["share_over_1000_us"] == pytest.approx(0.1)
    assert summary["share_over_2000_us"] == pytest.approx(0.001)
    assert summary["all_p99_us"] == pytest.approx(1500.0)
    assert summary["median_us"] == pytest.approx(1500.0) and summary["other_median_us"] == pytest.approx(400.0)
    assert summary["real_time_factor"] == pytest.approx(0.5)
