"""The push-recovery benchmark: the bisection on fake predicates, the journal and resuming, the report, and the same
table from a local process pool and from a Dask cluster on loopback."""

from __future__ import annotations

import json
import random
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import cached_robot

import dipmpc
from dipmpc.bench import ImpulseSearch, PushCell, TrialJournal, run_push_benchmark, run_searches
from dipmpc.bench import references
from dipmpc.bench.report import format_markdown, format_targets
from dipmpc.bounds import ankle_bound_ns, ankle_hip_bound_ns, push_geometry
from dipmpc.limits import planar_limits


def search_with(predicate, guesses=(35.3, 67.4), resolution_ns=1.0, **options) -> ImpulseSearch:
    """Run a search to its end, trials judged by ``predicate(impulse_ns) -> survived``."""
    search = ImpulseSearch(guesses, resolution_ns, **options)
    while (impulse := search.next_impulse_ns()) is not None:
        search.record(impulse, predicate(impulse))
    return search


# --- the bisection -----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("resolution_ns", [1.0, 0.5, 3.0])
def test_bisection_finds_a_threshold_to_the_resolution(resolution_ns):
    rng = random.Random(7)
    for threshold in [rng.uniform(0.0, 150.0) for _ in range(40)] + [0.2, 35.3, 67.4, 200.0]:
        search = search_with(lambda j: j <= threshold, resolution_ns=resolution_ns)
        assert search.done and not search.censored
        assert search.j_max_ns <= threshold < search.j_max_ns + resolution_ns, threshold
        assert search.first_failure_ns == pytest.approx(search.j_max_ns + resolution_ns)
        assert not search.survived_above_ns
        # Bracketing, bisection and two checks: logarithmic in the range over the resolution.
        assert len(search.outcomes) <= 14


def test_nothing_survives_and_everything_survives():
    none = search_with(lambda j: False)
    assert none.j_max_ns == 0.0 and none.first_failure_ns == 1.0 and not none.censored
    every = search_with(lambda j: True, max_impulse_ns=100.0)
    assert every.censored and every.j_max_ns == 100.0 and every.first_failure_ns is None


def test_non_monotone_survival_gives_a_conservative_j_max():
    # Survives up to 40 N s, except a hole at 19-21 N s; and a lucky recovery at 60-70 N s, where the bracketing
    # (at the 67.4 N s guess) lands first.
    def survives(j):
        return (j <= 40.0 and not 19.0 <= j <= 21.0) or 60.0 <= j <= 70.0

    search = search_with(survives)
    tried = search.outcomes
    assert tried[67.0] and search.j_max_ns == 18.0
    assert all(survived for impulse, survived in tried.items() if impulse <= search.j_max_ns)
    assert tried[search.j_max_ns + 1.0] is False
    assert search.survived_above_ns and all(j > search.first_failure_ns for j in search.survived_above_ns)


def test_search_rejects_off_grid_impulses_and_bad_arguments():
    search = ImpulseSearch([10.0], 2.0)
    with pytest.raises(ValueError, match="not on the search's grid"):
        search.record(3.0, True)
    with pytest.raises(ValueError, match="resolution_ns"):
        ImpulseSearch([10.0], 0.0)
    with pytest.raises(ValueError, match="check_fractions"):
        ImpulseSearch([10.0], check_fractions=(1.5,))


# --- sweeping with a journal -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FakeSpec:
    cell: str
    impulse_ns: float
    version: str = "1"


THRESHOLDS = {"a": 12.3, "b": 47.0, "c": 80.9}


class FakeTrial:
    """Survives below the cell's threshold; counts its calls, sleeps a random while, can break after some calls."""

    def __init__(self, break_after: int | None = None, seed: int = 0):
        self.calls = 0
        self.break_after = break_after
        self.rng = random.Random(seed)
        self.lock = threading.Lock()

    def __call__(self, spec: FakeSpec) -> dict:
        with self.lock:
            self.calls += 1
            if self.break_after is not None and self.calls > self.break_after:
                raise RuntimeError("the machine went down")
            delay = self.rng.uniform(0.0, 0.003)
        time.sleep(delay)
        return {"survived": spec.impulse_ns <= THRESHOLDS[spec.cell], "wall_time_s": delay}


def sweep(trial, journal=None, workers=3, version="1"):
    searches = {cell: ImpulseSearch([30.0, 60.0]) for cell in THRESHOLDS}
    with ThreadPoolExecutor(workers) as executor:
        stats = run_searches(searches, lambda cell, j: FakeSpec(cell, j, version), trial, executor, journal,
                             progress=False)  # fmt: skip
    return {cell: (s.j_max_ns, s.outcomes) for cell, s in searches.items()}, stats


def test_sweep_answers_do_not_depend_on_completion_order():
    sequential, _ = sweep(FakeTrial(), workers=1)
    for seed in range(3):
        parallel, stats = sweep(FakeTrial(seed=seed), workers=3)
        assert parallel == sequential
        assert stats.run == sum(len(outcomes) for _, outcomes in sequential.values())
    assert {cell: j_max for cell, (j_max, _) in sequential.items()} == {"a": 12.0, "b": 47.0, "c": 80.0}


def test_an_interrupted_sweep_resumes_without_rerunning_journaled_trials(tmp_path):
    path = tmp_path / "trials.jsonl"
    complete, _ = sweep(FakeTrial())
    total = sum(len(outcomes) for _, outcomes in complete.values())
    with pytest.raises(RuntimeError, match="went down"):
        sweep(FakeTrial(break_after=7), TrialJournal(path), workers=1)
    assert len(TrialJournal(path)) == 7
    resumed_trial = FakeTrial()
    resumed, stats = sweep(resumed_trial, TrialJournal(path))
    assert resumed == complete
    assert resumed_trial.calls == total - 7 and stats.reused == 7
    # Once complete, nothing runs again; a change of any input of the specification runs everything again.
    again = FakeTrial()
    assert sweep(again, TrialJournal(path))[0] == complete and again.calls == 0
    changed = FakeTrial()
    sweep(changed, TrialJournal(path), version="2")
    assert changed.calls == total


def test_a_line_cut_short_is_dropped_and_the_journal_goes_on(tmp_path):
    path = tmp_path / "trials.jsonl"
    journal = TrialJournal(path)
    journal.add(FakeSpec("a", 1.0), {"survived": True})
    with open(path, "a") as handle:
        handle.write('{"key": "abc", "spe')  # the process died in the middle of a write
    journal = TrialJournal(path)
    assert len(journal) == 1 and journal.get(FakeSpec("a", 1.0)) == {"survived": True}
    journal.add(FakeSpec("a", 2.0), {"survived": False})
    assert len(TrialJournal(path)) == 2
    assert all(json.loads(line) for line in path.read_text().splitlines())


# --- the report --------------------------------------------------------------------------------------------------


def test_targets_are_checked_with_their_factors_and_margins():
    rows = [
        {"robot": "r", "direction": direction, "strategy": strategy, "j_max_ns": j_max}
        for direction in ("forward", "backward")
        for strategy, j_max in (("pd", 30.0), ("com", 42.0), ("ankle", 46.0), ("hip", 46.5), ("full", 50.0),
                                ("full-arms-tied", 51.0))  # fmt: skip
    ]
    lines = format_targets(rows)
    assert "| r | forward | full ≥ 1.5 × pd | 50 vs 45 N·s (1.67 ×) | yes |" in lines
    assert "| r | forward | full ≥ 1.2 × com | 50 vs 50.4 N·s (1.19 ×) | no: short by 0.4 N·s |" in lines
    assert "| r | backward | full ≥ hip + 1 N·s | 50 vs 47.5 N·s (1.08 ×) | yes |" in lines
    assert "| r | backward | hip ≥ ankle + 1 N·s | 46.5 vs 47 N·s (1.01 ×) | no: short by 0.5 N·s |" in lines
    assert "| r | backward | full ≥ full-arms-tied | 50 vs 51 N·s (0.98 ×) | no: short by 1 N·s |" in lines
    assert any("Not checked" in line and "hip and ankle forward" in line for line in format_targets(rows[4:6]))


def result_row(strategy: str, j_max_ns: float) -> dict:
    """A row of results.json with the bounds at the CoM (what the bisection was bracketed from)."""
    return {"robot": "talos", "direction": "forward", "strategy": strategy, "j_max_ns": j_max_ns, "censored": False,
            "monotone": True, "first_failure_ns": j_max_ns + 1.0, "first_failure_reason": "fell", "trials": 7,
            "ankle_bound_ns": 35.3, "ankle_hip_bound_ns": 67.4}  # fmt: skip


def test_the_table_sets_the_robot_beside_its_template_with_the_bounds_at_the_push_point():
    reference = {"robot": "talos", "direction": "forward", "push_height_m": 1.256, "ankle_bound_ns": 26.8,
                 "ankle_hip_bound_ns": 48.0, "template_optimum_ns": 26.4}  # fmt: skip
    results = {
        "command": "dipmpc bench push", "protocol": {"settle_s": 1.0, "push_duration_s": 0.1, "observe_s": 4.0,
                                                      "resolution_ns": 1.0},
        "push_points": {"talos": {"body": "torso_2_link", "height_m": 1.256, "com_height_m": 0.877}},
        "rows": [result_row("pd", 21.0), result_row("ankle", 21.0)],
        "references": [{**reference, "strategy": "pd", "template_j_max_ns": None},
                       {**reference, "strategy": "ankle", "template_j_max_ns": 25.0}],
    }  # fmt: skip
    table = format_markdown(results)
    # 21 / 26.8 = 0.78, 21 / 48 = 0.44, 21 / 25 = 0.84; pd has no template.
    assert "| talos | forward | ankle | 21 | 26.8 | 0.78 | 48.0 | 0.44 | 25 | 0.84 | 7 | 22 N·s: fell |" in table
    assert "| talos | forward | pd | 21 | 26.8 | 0.78 | 48.0 | 0.44 | – | – | 7 | 22 N·s: fell |" in table
    assert "template J_max N·s | robot / template" in table
    # Results from before the references: the bounds at the CoM, no template columns.
    del results["references"]
    assert "| talos | forward | ankle | 21 | 35.3 | 0.59 | 67.4 | 0.31 | 7 | 22 N·s: fell |" in format_markdown(results)


def test_references_run_once_per_template_cell_and_come_back_from_the_journal(tmp_path, monkeypatch):
    computed = []

    def fake_reference(spec):
        computed.append(spec)
        return {"push_height_m": 1.256, "ankle_bound_ns": 26.8, "ankle_hip_bound_ns": 48.0,
                "template_j_max_ns": 20.0 + len(computed), "template_optimum_ns": 30.0}  # fmt: skip

    monkeypatch.setattr(references, "run_reference", fake_reference)
    robot = cached_robot("talos")
    cells = [PushCell("talos", d, s) for d in ("forward", "left") for s in ("pd", "ankle", "full", "full-arms-tied")]
    degrees = {"forward": 0.0, "left": 90.0}

    def reference_rows():
        with ThreadPoolExecutor(2) as executor:
            return references.PushReferences(cells, {"talos": robot}, degrees, 0.1, executor,
                                             TrialJournal(tmp_path / "trials.jsonl"), "code", {"talos": "robot"}).rows()

    rows = reference_rows()
    # ankle and full in both directions; pd and the arms tied have no template and are not sent.
    assert sorted((spec.direction_deg, spec.template_strategy) for spec in computed) == [
        (0.0, "ankle"), (0.0, "full"), (90.0, "ankle"), (90.0, "full")]  # fmt: skip
    by_cell = {(row["direction"], row["strategy"]): row for row in rows}
    assert by_cell["left", "pd"]["template_j_max_ns"] is None and by_cell["left", "full"]["template_j_max_ns"] > 20
    at_push_point = push_geometry(robot, 90.0, robot.push_point(robot.q_standing)[2])
    assert by_cell["left", "pd"]["ankle_bound_ns"] == pytest.approx(ankle_bound_ns(at_push_point))
    assert by_cell["left", "pd"]["ankle_hip_bound_ns"] == pytest.approx(ankle_hip_bound_ns(at_push_point))
    # A rerun takes them all from the journal.
    assert reference_rows() == rows and len(computed) == 4


# --- the real benchmark, locally and on Dask ---------------------------------------------------------------------

# A tiny sweep: one robot, one direction, pd, a short protocol and a coarse resolution.
TINY = dict(robots=["talos"], directions=["forward"], strategies=["pd"], settle_s=0.3, observe_s=1.0,
            resolution_ns=8.0, progress=False)  # fmt: skip


def test_local_pool_and_dask_cluster_give_the_same_table(tmp_path):
    distributed = pytest.importorskip("distributed", reason="the Dask scheduler needs 'distributed' (extra)")
    local = run_push_benchmark(out_dir=tmp_path / "local", workers=1, **TINY)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:  # fmt: skip
        remote = run_push_benchmark(out_dir=tmp_path / "dask", scheduler=cluster.scheduler_address, **TINY)
    assert remote["timing"]["where"].startswith("the Dask cluster at tcp://127.0.0.1:")
    assert remote["rows"] == local["rows"]
    row = local["rows"][0]
    assert row["strategy"] == "pd" and not row["arms_tied"] and row["trials"] == len(row["impulses_tried"])
    assert 0.0 < row["j_max_ns"] < row["first_failure_ns"] == row["j_max_ns"] + 8.0
    assert row["j_max_over_ankle_bound"] == pytest.approx(row["j_max_ns"] / row["ankle_bound_ns"])
    assert row["at_j_max"]["failure"] is None and row["at_first_failure"]["failure"] == row["first_failure_reason"]
    files = {path.name for path in (tmp_path / "local").iterdir()}
    assert {"results.json", "results.md", "j_max.png", "trials.jsonl"} <= files
    assert json.loads((tmp_path / "local" / "results.json").read_text())["rows"] == local["rows"]
    table = (tmp_path / "local" / "results.md").read_text()
    assert "`torso_2_link`" in table and f"| talos | forward | pd | {row['j_max_ns']:g} |" in table
    # pd has no template; its bounds are for the push at the trunk, above the CoM: lower than at the CoM.
    reference = local["references"][0]
    assert reference["template_j_max_ns"] is None and reference["ankle_bound_ns"] < row["ankle_bound_ns"]
    assert f"| {reference['ankle_bound_ns']:.1f} | " in table and "| – | – |" in table
    # Rerun in place: everything comes from the journal, the same numbers.
    rerun = run_push_benchmark(out_dir=tmp_path / "local", workers=1, **TINY)
    assert rerun["timing"]["trials_run"] == 0 and rerun["rows"] == local["rows"]


def test_a_robot_given_by_its_file_gets_its_references_in_the_table(tmp_path):
    # The rows name the robot by its label ("talos"), the references were made under the path given: the table must
    # still find them.
    path = str(Path(dipmpc.__file__).parent.parent / "robots" / "talos.toml")
    results = run_push_benchmark(out_dir=tmp_path, workers=1, **{**TINY, "robots": [path]})
    row, reference = results["rows"][0], results["references"][0]
    assert row["robot"] == reference["robot"] == "talos" and row["robot_file"] == path
    table = (tmp_path / "results.md").read_text()
    assert f"| talos | forward | pd | {row['j_max_ns']:g} | {reference['ankle_bound_ns']:.1f} | " in table


# --- the template benchmark's table --------------------------------------------------------------------------------


def test_template_table_sets_full_beside_the_optima_ratio_and_what_the_ankle_target_needs(capsys, benchmarks_importable):
    import template_push

    def row(strategy, j_max, optimum):
        return {"robot": "talos", "direction": "left", "strategy": strategy, "j_max_ns": j_max,
                "optimum_ns": optimum, "ankle_bound_ns": 9.0, "ankle_hip_bound_ns": 14.0}  # fmt: skip

    template_push.print_table([row("ankle", 10.0, 10.5), row("full", 11.0, 12.6), row("hip", 11.5, 12.0)])
    lines = {line.split()[2]: line.split() for line in capsys.readouterr().out.splitlines()
             if line.startswith("talos ")}  # fmt: skip
    # full: 11 / 10 = 1.10 < 1.2; the optima's own ratio 12.6 / 10.5 = 1.20; 1.2 x 10 asks 12 / 12.6 = 0.95 of it.
    assert lines["full"][-4:] == ["1.10", "MISS", "1.20", "0.95"]
    assert lines["full"][5:8] == ["0.87", "MISS", "0.90"]
    # Only full has the ratio columns; every row has its own optimum's share and mark.
    assert len(lines["ankle"]) == len(lines["hip"]) == len(lines["full"]) - 4
    assert lines["ankle"][5:8] == ["0.95", "ok", "0.95"] and lines["hip"][5:8] == ["0.96", "ok", "0.90"]


def test_template_table_says_how_each_cells_first_failure_failed(capsys, benchmarks_importable):
    import template_push

    failed = {"robot": "g1", "direction": "backward", "strategy": "ankle", "j_max_ns": 7.25, "optimum_ns": 7.7,
              "ankle_bound_ns": 7.8, "ankle_hip_bound_ns": 12.4, "first_failure_ns": 7.5,
              "first_failure_reason": "the foot tips over its back edge", "first_failure_time_s": 1.79}  # fmt: skip
    censored = {**failed, "strategy": "hip", "first_failure_ns": None, "first_failure_reason": None,
                "first_failure_time_s": None}  # fmt: skip
    template_push.print_table([failed, censored])
    out = capsys.readouterr().out
    assert "  g1     backward  ankle    7.50 N s: 1.79 s, the foot tips over its back edge" in out
    # A cell where nothing failed has no first failure to give.
    assert "hip  " not in out.split("First failure")[1]


def test_the_template_search_keeps_the_runs_that_failed_and_its_first_failure_is_one_step_above_j_max():
    from dipmpc.bench.template_push import search_impulses

    @dataclass
    class Run:
        survived: bool
        reason: str

    tried = []

    def trial(impulse):
        tried.append(impulse)
        return Run(impulse <= 6.5, "" if impulse <= 6.5 else f"fell under {impulse:g}")

    search, failed = search_impulses(trial, [4.0, 9.0], resolution_ns=0.5)
    assert search.j_max_ns == 6.5 and search.first_failure_ns == 7.0
    assert failed[7.0].reason == "fell under 7" and set(failed) == {i for i in tried if i > 6.5}


def test_a_template_trial_beyond_the_ankle_bound_reports_how_and_when_it_failed():
    from dipmpc.bench.template_push import template_trial

    robot = cached_robot("talos")
    params, limits = robot.pendulum_parameters["sagittal"], planar_limits(robot, "sagittal")
    nominal = robot.pendulum_state(robot.q_standing).plane("sagittal").q
    run = template_trial(params, limits, nominal, "ankle", 3 * ankle_bound_ns(push_geometry(robot, 0.0)), 1.0, 0.8)
    assert not run.survived and run.reason
    # It falls after the push has begun, within the trial.
    assert 0.0 < run.fall_time_s < 4.1


def test_the_templates_optimum_keeps_the_cop_margin_it_is_given_and_refuses_one_that_leaves_no_support(monkeypatch):
    import dipmpc.bench.template_push as template_push
    from dipmpc.optimum import OptimumResult

    seen = []

    def fake_optimum(params, limits, *args):
        seen.append(limits.cop_range_m)
        low, high = limits.cop_range_m
        # Its CoP on the front edge for two intervals of four, then 2 mm and 5 cm inside.
        return OptimumResult(100.0, 0.1, True, "Solve_Succeeded", None, None, [high, high, high - 0.002, 0.0])

    monkeypatch.setattr(template_push, "largest_recoverable_push", fake_optimum)
    monkeypatch.setattr(template_push, "template_trial", lambda *args: type("Run", (), {"survived": True})())
    robot = cached_robot("g1")
    full_range = planar_limits(robot, "sagittal").cop_range_m
    row = template_push.template_cell(robot, "forward", "ankle", resolution_ns=5.0, optimum_cop_margin_m=0.005)
    assert seen == [pytest.approx((full_range[0] + 0.005, full_range[1] - 0.005))]
    assert row["optimum_cop_margin_m"] == 0.005 and row["optimum_ns"] == pytest.approx(10.0)
    assert row["optimum_cop_at_edge_share"] == 0.5
    # Nothing failed up to the bracket's top: no first failure to report.
    assert row["first_failure_ns"] is None and row["first_failure_reason"] is None
    half_support = 0.5 * (full_range[1] - full_range[0])
    with pytest.raises(ValueError, match="optimum_cop_margin_m"):
        template_push.template_cell(robot, "forward", "ankle", optimum_cop_margin_m=half_support)
