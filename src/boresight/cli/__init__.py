"""The ``boresight`` command: argparse in, one library call per subcommand, results out.

Results go to stdout (``--json`` for machines), logs and errors to stderr.
Exit codes: 0 success; 1 the run completed but found nothing or rejected the
data; 2 bad usage or input.
"""

import argparse
import logging
import sys

from boresight import __version__
from boresight.cli import catalog, frames, info, simulate, solve, telemetry
from boresight.errors import BoresightError

EXIT_OK = 0
EXIT_NOT_FOUND = 1
EXIT_BAD_INPUT = 2

_SUBCOMMANDS = (info, catalog, frames, simulate, solve, telemetry)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``boresight`` command."""
    parser = argparse.ArgumentParser(
        prog="boresight",
        description="Star-field calibration of optoelectronic instruments and "
        "telemetry screening by characteristic functions.",
    )
    parser.add_argument("--version", action="version", version=f"boresight {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="log progress to stderr (-vv for debug)")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _SUBCOMMANDS:
        module.register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    _configure_logging(args.verbose)
    try:
        return int(args.run(args))
    except BoresightError as exc:
        print(f"boresight: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("boresight: interrupted", file=sys.stderr)
        return 130


def _configure_logging(verbosity: int) -> None:
    level = logging.WARNING if verbosity == 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("boresight: %(levelname)s: %(message)s"))
    root = logging.getLogger("boresight")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
