"""Subcommands of the `gisd` CLI; each module adds its parser and a `handler(args) -> exit code`."""

from __future__ import annotations

COMMANDS: list[str] = ["train", "eval", "report", "downstream", "sweep", "check_symmetry", "find_symmetry", "baseline"]


def register_all(subparsers) -> None:
    import importlib

    for name in COMMANDS:
        importlib.import_module(f"gisd.commands.{name}").register(subparsers)
