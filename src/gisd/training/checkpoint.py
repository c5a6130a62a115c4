"""Crash-safe, code-free checkpoints.

A checkpoint is a file written by `torch.save` holding only plain containers (dicts, lists, str, int,
float, bool, None) and tensors, and it is read back with `torch.load(weights_only=True)`, which refuses
anything else: a crafted pickle that would run code on load is rejected. Every file is written to a
temporary name, flushed with fsync and renamed over the target, so a kill at any moment leaves either
the old file or the new one, never half of one. A format tag and version travel in the file.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path

import torch

from gisd.errors import UserError

FORMAT = "gisd-checkpoint"
VERSION = 1


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, write) -> None:
    """Call write(fileobj) on a temporary file beside `path`, fsync it, then rename it over `path`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, lambda f: f.write(text.encode()))


def save_checkpoint(path: Path, payload: dict) -> None:
    """Write `payload` (plain containers and tensors only) atomically, tagged with the format version."""
    data = {"format": FORMAT, "version": VERSION, **payload}
    atomic_write_bytes(path, lambda f: torch.save(data, f))


def load_checkpoint(path: Path) -> dict:
    """Read a checkpoint without executing code; UserError says whether it is missing, truncated, unsafe or foreign."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "weights_only" in str(exc) or "Unsupported global" in str(exc) or "GLOBAL" in str(exc):
            raise UserError(f"checkpoint {path} contains objects that could run code on load; refused ({msg[:160]})") from None
        raise UserError(f"checkpoint {path} is corrupted ({msg[:160]})") from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"checkpoint {path} is truncated or corrupted ({text[:160]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise UserError(f"{path} is not a gisd checkpoint")
    if data.get("version") != VERSION:
        raise UserError(f"checkpoint {path} has format version {data.get('version')}, this gisd reads version {VERSION}")
    return data


def checkpoint_paths(folder: Path) -> list[Path]:
    """Checkpoints in a run folder, newest first (named ckpt_<epoch>.pt)."""
    found = []
    for p in Path(folder).glob("ckpt_*.pt"):
        try:
            found.append((int(p.stem.split("_", 1)[1]), p))
        except ValueError:
            continue
    return [p for _, p in sorted(found, reverse=True)]


def rotate(folder: Path, keep: int) -> None:
    for old in checkpoint_paths(folder)[keep:]:
        old.unlink(missing_ok=True)
