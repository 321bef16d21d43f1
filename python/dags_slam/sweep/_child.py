"""``python -m dags_slam.sweep._child PARENT_PID COMMAND ...``: one ``dags-slam`` command that
dies with the process that started it.

A sweep runs each cell as a child process of its worker (a thread of the local pool or a Ray
worker). When that worker is killed, the cell must not live on as an orphan writing into the
folder its retry uses: the child asks Linux to send it SIGKILL when its parent goes
(``prctl(PR_SET_PDEATHSIG)``), then checks that the parent has not already gone, then runs the
command as ``dags-slam`` would.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the cell may outlive a killed worker
        return
    if os.getppid() != parent:
        os._exit(128 + signal.SIGKILL)


def main() -> int:
    """Entry point (module docstring)."""
    if len(sys.argv) < 3:
        print("usage: python -m dags_slam.sweep._child PARENT_PID COMMAND [ARGS...]",
              file=sys.stderr)
        return 2
    _die_with_parent(int(sys.argv[1]))
    from dags_slam.cli import main as cli_main

    return cli_main(sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
