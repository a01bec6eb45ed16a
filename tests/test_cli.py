"""The command line, run as a user would run it."""

import json
import math
import subprocess
import sys

import pytest
from conftest import CONFIGURED_ROBOTS, cached_robot


def dipmpc(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipmpc.cli", *args], capture_output=True, text=True, check=check)


def test_robots_json_lists_masses():
    rows = json.loads(dipmpc("robots", "--json").stdout)
    by_name = {row["name"]: row for row in rows}
    for name in CONFIGURED_ROBOTS:
        row = by_name[name]
        assert row["mass_kg"] == pytest.approx(row["lower_mass_kg"] + row["upper_mass_kg"])
        assert row["mass_kg"] == pytest.approx(cached_robot(name).total_mass_kg)


def test_pendulum_json_has_both_planes():
    out = json.loads(dipmpc("pendulum", "talos", "--json").stdout)
    for key in ("m1_kg", "m2_kg", "l1_m", "l2_m", "com_error_m"):
        assert isinstance(out[key], float)
    assert out["com_error_m"] <= 1e-9
    for plane in ("sagittal", "frontal"):
        s = out[plane]
        assert s["k1"] == pytest.approx(s["d1_m"] / out["l1_m"])
        assert s["k2"] == pytest.approx(s["d2_m"] / out["l2_m"])
        assert abs(s["theta1_rad"]) < 0.2 and math.isfinite(s["theta2_rad"])


def test_pendulum_at_a_given_configuration():
    robot = cached_robot("g1")
    q = robot.q_standing.copy()
    q[2] += 0.5  # lifting the robot changes no pendulum coordinate
    standing = json.loads(dipmpc("pendulum", "g1", "--json").stdout)
    lifted = json.loads(dipmpc("pendulum", "g1", "--json", "--q=" + ",".join(map(str, q))).stdout)
    assert lifted["sagittal"]["theta1_rad"] == pytest.approx(standing["sagittal"]["theta1_rad"], abs=1e-9)


def test_cli_errors_are_one_line_with_the_fix():
    result = dipmpc("pendulum", "nao", check=False)
    assert result.returncode == 2
    assert "unknown robot 'nao'" in result.stderr and "Traceback" not in result.stderr
    result = dipmpc("pendulum", "talos", "--q", "1 2 3", check=False)
    assert result.returncode == 2 and "needs nq = 39" in result.stderr
    result = dipmpc("pendulum", "talos", "--posture", "crouch", check=False)
    assert result.returncode == 2 and "half_sitting" in result.stderr


def test_demo_defaults_push_talos_between_the_baselines_j_max_and_fulls():
    from dipmpc.cli import build_parser

    args = build_parser().parse_args(["demo"])
    assert (args.robot, args.impulse, args.direction, args.actuation) == ("talos", 31.0, "backward", None)


def test_demo_shows_pd_failing_and_full_recovering_side_by_side(tmp_path, monkeypatch):
    import io

    import dipmpc.demo
    from dipmpc.demo import run_demo

    monkeypatch.setattr(dipmpc.demo, "COMPILE_NOTICE_AFTER_S", 0.0)  # as if compiling: the notice must show
    notes = io.StringIO()
    # The default push with a shorter stand and watch: pd falls about 1.4 s after the push begins.
    run = run_demo(cached_robot("talos"), out_dir=tmp_path, settle_s=0.3, observe_s=1.6, notes=notes)
    text = notes.getvalue()
    pd, full = run.results
    assert (pd.strategy, full.strategy) == ("pd", "full")
    assert pd.impulse_ns == full.impulse_ns == 31.0 and pd.actuation == full.actuation == "torque"
    assert pd.fell and not pd.survived, pd.failure
    assert full.survived, full.failure
    assert full.max_hip_angle_deg > 5.0 > pd.max_hip_angle_deg  # full folds at the hip; pd stays stiff
    assert full.k1_range[1] - full.k1_range[0] > 0.01  # and moves its masses
    assert run.compiled and "compiling the controller's kernels" in text and "compiled in" in text
    assert "FAILED, fell" in text and "recovered" in text and "compiling took" in text
    assert sorted(path.name for path in run.written) == ["full.html", "pd.html", "push.png"]
    assert (tmp_path / "push.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for strategy in ("pd", "full"):
        html = (tmp_path / f"{strategy}.html").read_text()
        assert f"dipmpc demo talos: {strategy}" in html and "<script" in html
