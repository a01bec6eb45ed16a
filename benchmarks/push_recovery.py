"""The push-recovery benchmark (``docs/protocol.md``): J_max per robot, direction and strategy in MuJoCo, beside
the analytic ankle and ankle + hip bounds. The same as ``dipmpc bench push``, with the same options:

    python benchmarks/push_recovery.py [--robots talos g1] [--directions forward backward left right]
        [--strategies pd ankle hip full full-arms-tied] [--duration 0.1] [--workers N] [--scheduler ADDRESS]
        [--out results/push_recovery]

It writes ``results.json``, ``results.md`` and ``j_max.png`` into ``--out`` and journals every trial there
(``trials.jsonl``): rerunning the same command after an interruption resumes where it stopped.
"""

from __future__ import annotations

import sys

from dipmpc.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "push", *sys.argv[1:]]))
