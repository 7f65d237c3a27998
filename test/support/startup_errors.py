"""Start nodes with a bad parameter one after another in this one process, as ``python -m
MODULE --ros-args --params-file config/two_link.yaml -p ARG`` would each: a process per case
costs seconds of start-up on a small machine, a case here some milliseconds.

    python test/support/startup_errors.py OUT_DIR MODULE ARG [MODULE ARG ...]

Case K runs ``MODULE.main`` (the function ``python -m MODULE`` exits with) with this process's
standard output and error (the file descriptors, so rclpy's own log lines too) in
``OUT_DIR/K.out``; its return value goes to ``OUT_DIR/K.rc``: 1 and the traceback in the output
for an exception, the code for a ``SystemExit``.
"""

from __future__ import annotations

import faulthandler
import importlib
import os
import sys
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config" / "two_link.yaml"
#: seconds after which a case that has not returned dumps its threads' stacks
CASE_DUMP_S = 20.0


def run_case(module: str, arg: str, out: Path) -> int:
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    # a case takes milliseconds: one still running after CASE_DUMP_S writes every thread's stack
    # into its output, so that a hang shows where it is
    faulthandler.dump_traceback_later(CASE_DUMP_S, file=sys.stderr)
    try:
        return int(importlib.import_module(module).main([module, "--ros-args", "--params-file", str(CONFIG),
                                                         "-p", arg]))
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # as an uncaught exception ends a process: its traceback, status 1
        traceback.print_exc()
        return 1
    finally:
        faulthandler.cancel_dump_traceback_later()
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for s in saved:
            os.close(s)


def main(argv) -> int:
    out_dir = Path(argv[0])
    cases = argv[1:]
    for k in range(len(cases) // 2):
        rc = run_case(cases[2 * k], cases[2 * k + 1], out_dir / f"{k}.out")
        (out_dir / f"{k}.rc").write_text(str(rc))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
