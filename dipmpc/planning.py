"""Where the balance controller's MPC runs: within the tick that asks for a plan, or in a worker process beside the
robot loop.

A plan takes several times a whole tick's other work (the pendulum state, both planes' QPs, the sub-CoM references
and, in torque mode, the IK's reference step): solved within the tick that asks for it (``"inline"``), every
``mpc_every``-th tick overruns a 1 ms period. ``"background"`` hands the work to a worker process, a copy of the
controller forked when it is built, and takes the answer a fixed number of ticks later (``plan_latency_ticks``),
shifted to the current time: the plan's references are functions of the time since the state it was made from.

The answer is taken at that tick whether the worker was quick or not (it waits for a late one): a simulation gives
the same result on a quiet and on a loaded machine, and a robot loop keeps its deadline as long as a plan takes less
than the latency. A thread would not do: the MPC holds Python's global interpreter lock most of its time, and the
tick beside it would run at a third of its speed.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import mmap
import multiprocessing
import os
import pickle
import signal
import time
import traceback
import weakref
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .signals import die_with_parent

PLANNING = ("inline", "background")


class PlannerStopped(RuntimeError):
    """The worker process that plans in the background stopped: it died, or did not answer in time."""


class InlinePlanner:
    """Plans within the tick: :meth:`collect` returns what the last :meth:`request` computed."""

    latency_ticks = 0

    def __init__(self, work: Callable[..., Any]):
        self._work = work
        self._answer = None

    def request(self, *arguments) -> None:
        self._answer = self._work(*arguments)

    def collect(self):
        answer, self._answer = self._answer, None
        return answer

    def reset(self, *arguments) -> None:
        self._answer = None

    def close(self) -> None:
        pass


class BackgroundPlanner:
    """Plans in a forked worker process.

    Args:
        work: Called in the worker with a request's arguments; returns the answer.
        reset: Called in the worker with :meth:`reset`'s arguments (picklable).
        codec: How requests and answers cross (see :class:`PlanCodec`): only objects both processes do not hold.
        latency_ticks: How many ticks after its request a plan is taken (>= 1).
        warm_up: Called in the worker before it takes requests (the planner is built once it has returned).

    The worker is a fork of the process that builds the planner, made at once: it holds a copy of everything
    ``work`` uses as it is then. Requests and answers cross through memory the two processes share, each signalled
    by a semaphore: a pipe's system calls cost a tick 50-100 µs per message on a virtual machine, shared memory a
    few. The worker ends with :meth:`close`, when the planner is garbage-collected, or when its parent process
    dies.
    """

    def __init__(self, work, reset, codec: "PlanCodec", latency_ticks: int, warm_up=None):
        if not hasattr(os, "fork"):
            raise RuntimeError(
                "planning='background' forks a worker process, which this platform cannot: use planning='inline'"
            )
        _check_openmp_forks()
        self.latency_ticks = int(latency_ticks)
        self._codec = codec
        self._pending = 0
        self._mailbox = mailbox = _Mailbox(codec.request_size)
        # Not a multiprocessing.Process: it would hold on to ``work`` (the controller) in this process.
        self._process = _Worker(_serve, (mailbox, work, reset, codec, os.getpid(), warm_up))
        self._finalizer = weakref.finalize(self, _stop, self._process, mailbox)
        self._wait()  # until the worker is ready

    def request(self, *arguments) -> None:
        """Ask for a plan (at most one at a time: :meth:`collect` it before the next)."""
        if self._pending:
            raise RuntimeError("a plan is still being made: collect it before asking for the next")
        # A worker that died is noticed when the answer is waited for (a check here would cost a system call).
        mailbox = self._mailbox
        self._codec.write_request(arguments, mailbox.request)
        mailbox.post(_PLAN)
        self._pending = 1

    def collect(self):
        """The answer to the last request (waits for it)."""
        if not self._pending:
            raise RuntimeError("no plan was requested")
        self._pending = 0
        kind, header, shapes = self._wait()
        if kind == _ERROR:
            raise ValueError(f"the planning process failed: {header}")
        return self._codec.unpack(header, ArrayUnpacker(shapes, self._mailbox.answer_floats()))

    def reset(self, *arguments) -> None:
        """Drop the answer not yet collected and reset the worker (waits until it has)."""
        if self._pending:
            self._pending = 0
            self._wait()
        self._mailbox.post(_RESET, arguments)
        self._wait()

    def close(self) -> None:
        self._finalizer()

    def _wait(self) -> tuple:
        mailbox = self._mailbox
        waited_s = 0.0
        while not mailbox.answered.acquire(timeout=0.1):
            if not self._process.is_alive():
                raise PlannerStopped(f"the planning process stopped (exit code {self._process.exitcode})")
            waited_s += 0.1
            if waited_s >= self.stall_timeout_s:
                self._process.kill()
                raise PlannerStopped(f"the planning process did not answer within {self.stall_timeout_s:g} s")
        return mailbox.answer()

    # How long (s) a late answer is waited for before the worker is given up as stalled.
    stall_timeout_s = 2.0


class _Worker:
    """A forked child process running ``target(*arguments)``, with the part of :class:`multiprocessing.Process`'s
    interface the planner needs."""

    def __init__(self, target, arguments: tuple):
        self.exitcode: int | None = None
        self.pid = os.fork()
        if self.pid == 0:  # the child: run the target, then end without the parent's exit handlers
            code = 0
            try:
                target(*arguments)
            except BaseException:
                traceback.print_exc()
                code = 1
            finally:
                os._exit(code)

    def is_alive(self) -> bool:
        if self.exitcode is not None:
            return False
        pid, status = os.waitpid(self.pid, os.WNOHANG)
        if pid == 0:
            return True
        self.exitcode = os.waitstatus_to_exitcode(status)
        return False

    def kill(self) -> None:
        if self.is_alive():
            os.kill(self.pid, signal.SIGKILL)

    def join(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while self.is_alive() and time.monotonic() < deadline:
            time.sleep(0.005)


class PlanCodec:
    """How a planner's requests and answers cross between the processes (see :class:`BackgroundPlanner`).

    ``request_size`` floats carry a request: ``write_request(arguments, floats)`` in the robot loop,
    ``read_request(floats)`` (the arguments again) in the worker. ``pack(answer, arrays)`` in the worker returns
    the answer as plain picklable values, its arrays put in an :class:`ArrayPacker`; ``unpack(values, arrays)`` in
    the robot loop builds it again from those and an :class:`ArrayUnpacker`.
    """

    request_size: int

    def write_request(self, arguments: tuple, floats: np.ndarray) -> None:
        raise NotImplementedError

    def read_request(self, floats: np.ndarray) -> tuple:
        raise NotImplementedError

    def pack(self, answer, arrays: "ArrayPacker"):
        raise NotImplementedError

    def unpack(self, values, arrays: "ArrayUnpacker"):
        raise NotImplementedError


# Message kinds.
_PLAN, _RESET, _STOP, _ERROR = 1, 2, 3, 4


class _Mailbox:
    """Memory shared by the robot loop and its planner (an anonymous mapping, inherited by the fork): one request
    and one answer at a time, each handed over by a semaphore."""

    _CONTROL = 8  # int64 slots: request kind, request bytes, answer kind, answer bytes, answer floats
    _BYTES = 1 << 18  # per direction, for pickled values
    _FLOATS = 1 << 19  # of the answer

    def __init__(self, request_size: int):
        self._request_size = int(request_size)
        size = 8 * (self._CONTROL + self._request_size + self._FLOATS) + 2 * self._BYTES
        self._memory = mmap.mmap(-1, size)
        offset = 8 * self._CONTROL
        self._control = np.frombuffer(self._memory, dtype=np.int64, count=self._CONTROL)
        self.request = np.frombuffer(self._memory, dtype=float, count=self._request_size, offset=offset)
        offset += 8 * self._request_size
        self._floats = np.frombuffer(self._memory, dtype=float, count=self._FLOATS, offset=offset)
        offset += 8 * self._FLOATS
        self._request_bytes = slice(offset, offset + self._BYTES)
        self._answer_bytes = slice(offset + self._BYTES, offset + 2 * self._BYTES)
        context = multiprocessing.get_context("fork")
        self.requested, self.answered = context.Semaphore(0), context.Semaphore(0)
        self._last_answer = (b"", None)

    # The robot loop's side.
    def post(self, kind: int, values=None) -> None:
        if values is not None:
            self._control[1] = self._write(self._request_bytes, values)
        self._control[0] = kind
        self.requested.release()

    def answer(self) -> tuple:
        """``(kind, values, shapes)`` of the last answer."""
        control = self._control
        data = self._memory[self._answer_bytes.start:self._answer_bytes.start + control[3]]
        # Plans differ in their floats, which cross apart: their pickled values mostly repeat, and reading them
        # again costs the tick that takes a plan tens of µs.
        if data != self._last_answer[0]:
            self._last_answer = (data, pickle.loads(data))
        values, shapes = self._last_answer[1]
        return int(control[2]), values, shapes

    def answer_floats(self) -> np.ndarray:
        """A copy of the answer's floats: the worker writes the next answer into the same memory."""
        return self._floats[:self._control[4]].copy()

    # The worker's side.
    def next_request(self) -> tuple:
        """``(kind, values)`` of the next request (waits for it)."""
        self.requested.acquire()
        control = self._control
        kind = int(control[0])
        values = None
        if kind == _RESET:
            values = pickle.loads(self._memory[self._request_bytes.start:self._request_bytes.start + control[1]])
        return kind, values

    def reply(self, kind: int, values=None, shapes=(), floats: int = 0) -> None:
        control = self._control
        control[3] = self._write(self._answer_bytes, (values, shapes))
        control[2], control[4] = kind, floats
        self.answered.release()

    def answer_buffer(self) -> np.ndarray:
        return self._floats

    def _write(self, region: slice, values) -> int:
        data = pickle.dumps(values, protocol=pickle.HIGHEST_PROTOCOL)
        if len(data) > region.stop - region.start:
            raise ValueError(f"a planner message of {len(data)} bytes does not fit in {region.stop - region.start}")
        self._memory[region.start:region.start + len(data)] = data
        return len(data)


def _serve(mailbox: _Mailbox, work, reset, codec: PlanCodec, parent_pid: int, warm_up) -> None:
    """The worker's loop: warm up, say so, then answer requests in order until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the robot loop's to handle
    die_with_parent(parent_pid)
    _yield_to_the_loop()
    if warm_up is not None:
        try:
            warm_up()
        except Exception:  # only slower first plans: the plans themselves say whether they fail
            traceback.print_exc()
    mailbox.reply(_RESET)
    while True:
        kind, values = mailbox.next_request()
        if kind == _STOP:
            return
        if kind == _RESET:
            reset(*values)
            mailbox.reply(_RESET)
            continue
        try:
            arrays = ArrayPacker(mailbox.answer_buffer())
            header = codec.pack(work(*codec.read_request(mailbox.request)), arrays)
        except Exception as error:  # the robot loop decides what a failed plan means
            mailbox.reply(_ERROR, f"{type(error).__name__}: {error}")
            continue
        mailbox.reply(_PLAN, header, arrays.shapes, arrays.size)


def single_threaded_openmp() -> None:
    """Run OpenMP (which ProxQP and Pinocchio parallelise some loops with) on one thread in this process and the
    processes it starts, unless ``OMP_NUM_THREADS`` says otherwise.

    At a balance controller's problem sizes the threads add latency (their wake-ups and spin-waits) rather than
    speed, and a process forked from one whose OpenMP has run a parallel region on several threads hangs at its
    own first one (its team's threads were not copied): a background planner would never answer. dipmpc calls this
    when it is imported; the environment variable covers processes started later, the call a libgomp that is loaded
    already (Pinocchio imported first).
    """
    if "OMP_NUM_THREADS" in os.environ:
        return
    os.environ["OMP_NUM_THREADS"] = "1"
    library = _loaded_libgomp()
    if library is not None:
        library.omp_set_num_threads(1)


def _loaded_libgomp():
    """GNU OpenMP's library if this process has loaded it, else ``None``."""
    try:
        return ctypes.CDLL("libgomp.so.1", mode=getattr(os, "RTLD_NOLOAD", 0) | ctypes.RTLD_GLOBAL)
    except OSError:
        return None


def _check_openmp_forks() -> None:
    library = _loaded_libgomp()
    if library is not None and library.omp_get_max_threads() > 1:
        raise RuntimeError(
            f"planning='background' forks a worker, and OpenMP runs on {library.omp_get_max_threads()} threads here "
            "(OMP_NUM_THREADS): a forked process hangs in OpenMP's first parallel region. Set OMP_NUM_THREADS=1 "
            "before Python starts, or use planning='inline'"
        )


def _yield_to_the_loop() -> None:
    """Keep the worker from preempting the robot loop when a request wakes it on the loop's core: Linux's batch
    policy gives a woken process no precedence over the running one (a request otherwise costs the tick the
    worker's first time slice)."""
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_BATCH"):
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except OSError:
            pass


def _stop(process, mailbox: _Mailbox) -> None:
    if process.is_alive():
        mailbox.post(_STOP)
        process.join(timeout=1.0)
    if process.is_alive():
        process.kill()
        process.join(timeout=1.0)


class ArrayPacker:
    """Gathers the arrays of an answer, one after the other, into one float buffer, each replaced by its index: one
    buffer crosses much faster than many small arrays."""

    def __init__(self, buffer: np.ndarray):
        self._buffer = buffer
        self.shapes: list[tuple] = []
        self.size = 0

    def put(self, array) -> int:
        array = np.asarray(array, dtype=float)
        end = self.size + array.size
        if end > self._buffer.size:
            raise ValueError(f"a plan's arrays do not fit in the planner's {self._buffer.size} floats")
        self._buffer[self.size:end] = array.ravel()
        self.shapes.append(array.shape)
        self.size = end
        return len(self.shapes) - 1


class ArrayUnpacker:
    """The arrays an :class:`ArrayPacker` gathered, as views of the floats that crossed, each made when asked for
    (the tick that takes a plan makes a few dozen: their layout is worked out once per layout)."""

    def __init__(self, shapes, buffer: np.ndarray):
        self._layout = _layout(shapes)
        self._buffer = buffer

    def get(self, index: int) -> np.ndarray:
        start, end, shape = self._layout[index]
        view = self._buffer[start:end]
        return view if len(shape) == 1 else view.reshape(shape)

    def number(self, index: int) -> float:
        """The one float of a scalar the packer was given."""
        return float(self._buffer[self._layout[index][0]])


_LAYOUTS: dict[tuple, list] = {}


def _layout(shapes) -> list[tuple[int, int, tuple]]:
    """``(start, end, shape)`` of each array in the floats, for a list of shapes."""
    key = tuple(shapes)
    layout = _LAYOUTS.get(key)
    if layout is None:
        if len(_LAYOUTS) > 64:  # layouts repeat: a few per controller
            _LAYOUTS.clear()
        layout, start = [], 0
        for shape in key:
            end = start + math.prod(shape)
            layout.append((start, end, tuple(shape)))
            start = end
        _LAYOUTS[key] = layout
    return layout


def pack_plan(plan, mpcs: dict, arrays: ArrayPacker) -> tuple:
    """A plan as plain values, without the objects its planes share with their MPCs (the condensed problem, the
    pendulum), which the robot loop's process holds too, and with its arrays in ``arrays``: :func:`unpack_plan`
    builds it again."""
    packed = []
    for plane, planar in plan.planes.items():
        mpc = mpcs[plane]
        shared = {id(getattr(mpc, name)): name for name in ("problem", "pendulum") if hasattr(mpc, name)}
        values = []
        for entry in dataclasses.fields(planar):
            value = getattr(planar, entry.name)
            if id(value) in shared:
                values.append((_SHARED, shared[id(value)]))
            elif isinstance(value, np.ndarray):
                values.append((_ARRAY, arrays.put(value)))
            elif type(value) in (float, int):
                values.append((_NUMBER, (type(value), arrays.put(value))))
            elif isinstance(value, dict) and all(type(number) is float for number in value.values()):
                values.append((_FLOATS, (tuple(value), arrays.put(list(value.values())))))
            else:
                values.append((_VALUE, value))
        packed.append((plane, type(planar), values))
    return plan.status, tuple(packed)


def unpack_plan(packed: tuple, mpcs: dict, plan_type, arrays: ArrayUnpacker):
    """The plan :func:`pack_plan` packed. Its status is there at once; each plane's plan is built when first read
    (the robot loop reads a plan's status every tick, its planes seldom, and building them costs the tick that takes
    a plan tens of µs)."""
    status, planes = packed
    plan = plan_type(_PlanesToUnpack(planes, mpcs, arrays))
    plan.__dict__["status"] = status  # Plan.status is a cached property: its value, known already
    return plan


class _PlanesToUnpack(Mapping):
    """A plan's planes by name, each built from what crossed when first asked for."""

    def __init__(self, packed: tuple, mpcs: dict, arrays: ArrayUnpacker):
        self._packed = {plane: (planar_type, values) for plane, planar_type, values in packed}
        self._mpcs, self._arrays = mpcs, arrays
        self._built: dict = {}

    def __getitem__(self, plane: str):
        planar = self._built.get(plane)
        if planar is None:
            planar_type, values = self._packed[plane]
            planar = self._built[plane] = planar_type(*(self._value(plane, kind, value) for kind, value in values))
        return planar

    def _value(self, plane: str, kind: int, value):
        if kind == _SHARED:
            return getattr(self._mpcs[plane], value)
        if kind == _ARRAY:
            return self._arrays.get(value)
        if kind == _NUMBER:
            return value[0](self._arrays.number(value[1]))
        if kind == _FLOATS:
            return dict(zip(value[0], self._arrays.get(value[1]).tolist()))
        return value

    def __iter__(self):
        return iter(self._packed)

    def __len__(self) -> int:
        return len(self._packed)

    def __repr__(self) -> str:
        return repr(dict(self))


# What a packed plan's entries hold.
_SHARED, _ARRAY, _NUMBER, _FLOATS, _VALUE = 0, 1, 2, 3, 4
