"""A mkdocs hook: the CLI page's `<!-- gisd help -->` marker becomes each command's --help, generated at build
time from `gisd.cli.build_parser`, so the page cannot drift from the parser."""

from __future__ import annotations

import argparse
import os

MARKER = "<!-- gisd help -->"


def command_helps() -> str:
    from gisd.cli import build_parser

    os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal; the page's code blocks are 100 wide
    parser = build_parser()
    parts = [f"## gisd\n\n```text\n{parser.format_help()}```\n"]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, command in sub.choices.items():
        parts.append(f"## gisd {name}\n\n```text\n{command.format_help()}```\n")
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    return markdown.replace(MARKER, command_helps()) if MARKER in markdown else markdown
