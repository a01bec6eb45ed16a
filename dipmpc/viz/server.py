"""meshcat server processes that dipmpc starts, and ends.

meshcat 0.3.2 starts its server as a child process and only kills it at interpreter exit; its
``Visualizer.close()`` is broken. :class:`MeshcatServer` ends the process itself: when the ``with`` block exits
(also on an error or Ctrl-C), when :meth:`MeshcatServer.close` is called, or at the latest at interpreter exit.
"""

from __future__ import annotations

import contextlib
import io
import subprocess
import threading
import weakref

import meshcat

from ..errors import DipmpcError

_TERMINATE_TIMEOUT_S = 5.0


class VisualizationError(DipmpcError):
    """The viewer cannot start, load a robot or write a recording."""


class MeshcatServer:
    """A meshcat server on localhost and a client connected to it.

    Attributes:
        visualizer: The ``meshcat.Visualizer`` talking to this server.
        process: The server's process.
        url: Where a browser shows the scene (``http://127.0.0.1:<port>/static/``).
    """

    def __init__(self):
        try:
            # meshcat prints its URL on stdout; the callers print it when their user needs it.
            with contextlib.redirect_stdout(io.StringIO()):
                self.visualizer = meshcat.Visualizer()
        except RuntimeError as error:
            raise VisualizationError(
                f"cannot start a meshcat server ({error}); check that ports 6000 (zmq) and 7000 (web) onwards "
                "are free on localhost"
            ) from None
        window = self.visualizer.window
        self.process: subprocess.Popen = window.server_proc
        self.url: str = window.web_url
        # The server logs every browser connection into pipes that nobody reads: once one is full, the server
        # blocks, and every client waiting for its reply with it.
        drains = [
            threading.Thread(target=_drain, args=(pipe,), name="meshcat-server-output", daemon=True)
            for pipe in (self.process.stdout, self.process.stderr)
        ]
        for drain in drains:
            drain.start()
        self._finalizer = weakref.finalize(self, _end_server, self.process, window.zmq_socket, drains)

    @property
    def running(self) -> bool:
        """Whether the server process is still alive."""
        return self.process.poll() is None

    def close(self) -> None:
        """End the server process (once; later calls do nothing)."""
        self._finalizer()

    def __enter__(self) -> "MeshcatServer":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def _drain(pipe) -> None:
    with pipe:
        while pipe.read1(65536):
            pass


def _end_server(process: subprocess.Popen, socket, drains: list[threading.Thread]) -> None:
    socket.close(linger=0)  # a pending request would otherwise block the interpreter's exit
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=_TERMINATE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    for drain in drains:  # the pipes reach their end with the process
        drain.join(timeout=_TERMINATE_TIMEOUT_S)
