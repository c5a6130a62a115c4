"""The `gisd` command: one subcommand per task of the method (train, eval, check-symmetry, …)."""

from __future__ import annotations

import argparse
import io
import os
import sys

from gisd import __version__
from gisd.errors import UserError


def printable(text: str) -> str:
    """`text` on one line: control characters (a newline or carriage return in an argument) escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error and exit code 2 (argparse's own convention)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {printable(message)}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gisd", description="Symmetry-aware unsupervised skill discovery (GISD and METRA).")
    parser.add_argument("--version", action="version", version=f"gisd {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    from gisd.commands import register_all

    register_all(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        names = [n for n in (exc.filename, exc.filename2) if n is not None]
        return exc.strerror + (f": {' -> '.join(map(str, names))}" if names else "")
    if isinstance(exc, MemoryError):
        return f"out of memory{f' ({exc})' if str(exc) else ''}; use smaller sizes (buffer_size, num_envs, hidden, batch_size)"
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _flush_stdout() -> None:
    """Flush stdout inside the error handling: a full disk or a closed pipe there is this command's error.
    After a failed flush stdout is pointed at os.devnull, so the interpreter's own flush at exit stays quiet."""
    try:
        sys.stdout.flush()
    except OSError:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            pass
        raise


def main(argv: list[str] | None = None) -> int:
    """Run one command; bad input, an unusable folder, a full disk or too little memory print one line and
    return 2 (`--debug` shows the traceback instead)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        code = int(args.handler(args) or 0)
        _flush_stdout()
        return code
    except (UserError, ValueError, OSError, MemoryError) as exc:
        if args.debug:
            raise
        try:
            _flush_stdout()
        except OSError:
            pass
        print(f"gisd {args.command}: error: {printable(_one_line(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        print(f"gisd {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
