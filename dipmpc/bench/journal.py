"""An append-only journal of finished trials: what lets an interrupted benchmark resume where it stopped.

One JSON object per line, ``{"key": ..., "spec": ..., "result": ...}``. The key is a hash of the whole trial
specification (a dataclass holding every input that changes the outcome: robot, controller, push, protocol,
fingerprints of the code and the robot files), so a trial is reused only when it would run exactly the same.
Each line is flushed and synced as the trial finishes; a line cut short by an interruption is dropped on reopening.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any


def spec_key(spec: Any) -> str:
    """The journal key of a trial specification (a dataclass of JSON values)."""
    text = json.dumps(dataclasses.asdict(spec), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class TrialJournal:
    """Finished trials, kept in ``path`` (created if missing), looked up by their specification."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._results: dict[str, dict] = {}
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        data = self.path.read_bytes()
        complete = data[: data.rfind(b"\n") + 1]
        if len(complete) != len(data):
            # An interrupted write left part of a line: drop it, so the next line starts clean.
            with open(self.path, "r+b") as handle:
                handle.truncate(len(complete))
        for line in complete.decode().splitlines():
            if line.strip():
                entry = json.loads(line)
                self._results[entry["key"]] = entry["result"]

    def __len__(self) -> int:
        return len(self._results)

    def get(self, spec: Any) -> dict | None:
        """The result journaled for ``spec``, or ``None``."""
        return self._results.get(spec_key(spec))

    def add(self, spec: Any, result: dict) -> None:
        """Journal the ``result`` (a dict of JSON values) of the trial ``spec``."""
        key = spec_key(spec)
        line = json.dumps({"key": key, "spec": dataclasses.asdict(spec), "result": result}, sort_keys=True)
        with open(self.path, "a") as handle:
            handle.write(line + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        self._results[key] = result
