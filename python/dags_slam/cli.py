"""The ``dags-slam`` command line.

Each subcommand lives in ``dags_slam.commands.<name>`` and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (a callable taking the parsed namespace and returning an
exit code). Errors users can fix (missing files, malformed input) are raised as
:class:`dags_slam.errors.DagsError` and printed as one line, not as a traceback (exit 2); bad
flags and numbers are refused by argparse (exit 2, see ``commands._args``). Output piped into a
reader that closes early (``| head``) ends the command quietly with 141 (128 + SIGPIPE, what a
shell reports for a command killed by the broken pipe); Ctrl-C ends it with 130 after the
command has written what it had (``dags_slam.frames.track_to_files``).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from typing import Optional, Sequence

import dags_slam
from dags_slam.errors import DagsError

COMMANDS = ("demo", "synth", "eval", "track", "map", "segment", "run", "odometry", "sweep")


class _VersionAction(argparse.Action):
    """``--version``: looks the version up only when asked (``dags_slam.__version__`` may import
    the compiled core in a source tree, which other commands must not need)."""

    def __call__(self, parser, namespace, values, option_string=None):
        sys.stdout.write(f"dags-slam {dags_slam.__version__}\n")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dags-slam",
        description="Dynamic-aware 3D Gaussian Splatting SLAM for RGB-D cameras.",
    )
    parser.add_argument("--version", action=_VersionAction, nargs=0,
                        help="show program's version number and exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"dags_slam.commands.{name}")
        module.register(subparsers)
    return parser


EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE
EXIT_INTERRUPTED = 130  # 128 + SIGINT


def _quiet_stdout() -> None:
    """After a broken pipe: send what is still buffered (and later prints) to /dev/null, so the
    interpreter's final flush does not raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout without a file descriptor (tests)
        pass


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)
    except SystemExit as exit_:  # --help, --version, or argparse's usage error (exit 2)
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else 2)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit flush
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        print(f"dags-slam {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except DagsError as err:
        print(f"dags-slam {args.command}: error: {err}", file=sys.stderr)
        return 2
    except ValueError as err:
        # The compiled engine reports bad input (NaN, wrong sizes, invalid settings) as
        # ValueError naming the field; show it like any other input error.
        print(f"dags-slam {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
