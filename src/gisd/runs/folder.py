"""A run's folder: created once, with config.json and provenance.json, and continued by `--resume` only when
it holds a run of the same config. Which fields a resume may change (train longer, on another device, with
other threads) is each kind of run's own list; every other difference is refused before anything is built."""

from __future__ import annotations

import os
from pathlib import Path

from gisd.errors import UserError
from gisd.runs import provenance

CONFIG = "config.json"


def config_changes(mine: dict, theirs: dict, resumable: tuple[str, ...] = ()) -> str:
    """The fields (other than `resumable`) where two configs differ, as text; empty when they agree."""
    diff = sorted(k for k in mine if k not in resumable and mine[k] != theirs.get(k))
    return ", ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} here" for k in diff[:4])


def check_writable(out: Path) -> None:
    """Refuse a folder that cannot be made, before anything is written."""
    existing = next((p for p in (out, *out.absolute().parents) if p.exists()), None)
    if existing is not None and not existing.is_dir():
        raise UserError(f"cannot write to {out}: {existing} is not a folder")
    if existing is not None and not os.access(existing, os.W_OK | os.X_OK):
        raise UserError(f"cannot write to {out}: {existing} is not writable")


def check_resumable(out: Path, cfg, resumable: tuple[str, ...], what: str = "run") -> bool:
    """Whether `out` holds a `what` made with `cfg` (False: none yet); UserError if it is no folder, holds
    something else, or a run of another config (the `resumable` fields aside)."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--resume: {out} is not a folder")
    path = out / CONFIG
    if not path.exists():
        return False
    try:
        saved = type(cfg).load(path)
    except UserError as exc:
        raise UserError(f"--resume: {out} holds no {what}: {exc}") from None
    diff = config_changes(cfg.to_dict(), saved.to_dict(), resumable)
    if diff:
        raise UserError(f"--resume: {out} was made with another config ({diff})")
    return True


def check_creatable(out: Path, what: str = "run") -> None:
    """Refuse, before anything is built, a folder that holds a run already."""
    if (out / CONFIG).exists():
        raise UserError(f"{out} already holds a {what}; pass --resume to continue it or choose another --out")


def create(out: Path, cfg, threads: int | None, extra: dict | None = None) -> None:
    """The folder with the run's config.json and provenance.json (`threads`: the config's thread setting;
    `extra`: more of what made the run, `provenance.record`)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        cfg.save(out / CONFIG)
        provenance.record(out, threads=threads, extra=extra)
    except OSError as exc:
        raise UserError(f"cannot write to {out}: {exc.strerror or exc}") from None
