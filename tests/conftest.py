import functools
import signal
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

sys.path.insert(0, str(Path(__file__).parent))

import dipmpc  # noqa: E402

CONFIGURED_ROBOTS = ("talos", "g1", "icub")


@functools.lru_cache(maxsize=None)
def cached_robot(name: str) -> dipmpc.Humanoid:
    return dipmpc.load_robot(name)


@pytest.fixture(params=CONFIGURED_ROBOTS)
def robot(request) -> dipmpc.Humanoid:
    return cached_robot(request.param)


@pytest.fixture
def benchmarks_importable(monkeypatch) -> None:
    """The scripts in ``benchmarks/`` importable by name, for this test only."""
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "benchmarks"))


def random_configuration(robot: dipmpc.Humanoid, rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
    """A configuration around the standing posture: joints uniform in their limits (within ``spread`` rad of
    standing), the base moved by up to 0.2 m and turned by up to 0.3 rad."""
    model = robot.model
    q = robot.q_standing.copy()
    low = np.maximum(model.lowerPositionLimit[7:], q[7:] - spread)
    high = np.minimum(model.upperPositionLimit[7:], q[7:] + spread)
    q[7:] = rng.uniform(low, high)
    q[:3] += rng.uniform(-0.2, 0.2, 3)
    rotation = pin.exp3(rng.uniform(-0.3, 0.3, 3)) @ pin.Quaternion(q[3:7]).toRotationMatrix()
    q[3:7] = pin.Quaternion(rotation).coeffs()
    return q


def as_from_a_terminal() -> None:
    """``preexec_fn`` for a command a test interrupts with SIGINT, as Ctrl-C would.

    A shell starts background jobs (``cmd &``, ``nohup``) with SIGINT ignored, their children inherit that, and a
    Python started so installs no KeyboardInterrupt handler: the command would never see the test's Ctrl-C. Start
    it with SIGINT at its default, as a terminal would, however the tests themselves were started.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
