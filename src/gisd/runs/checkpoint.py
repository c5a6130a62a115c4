"""Crash-safe, code-free checkpoints, and the files beside them written the same way.

A checkpoint is a file written by `torch.save` (a zip archive) holding only plain containers (dicts,
lists, str, int, float, bool, None) and tensors. Reading one checks, in order, that it is a zip archive
(a file cut short by a full disk or a copy has lost its directory at the end), that every member matches
the CRC-32 the archive records for it (torch itself does not check, so flipped bytes in a tensor would
otherwise load silently), and then unpickles it with `torch.load(weights_only=True)`, which refuses any
object but those plain types: a crafted pickle that would run code on load is rejected before it runs.
A format tag and version travel in the file.

Every file is written to a temporary name beside its target, flushed with fsync and renamed over it, so a
kill at any moment leaves either the old file or the new one, never half of one; a temporary left by a
kill is removed the next time the folder is resumed.

A run's checkpoint carries its RNG states (numpy's as plain ints and strings, `rng_state_to`), and a resumed
run continues from the newest checkpoint that loads and fits it (`restore_newest`), reporting each newer one
it had to pass over.
"""

from __future__ import annotations

import os
import pickle
import sys
import tempfile
import zipfile
import zlib
from contextlib import contextmanager
from pathlib import Path

import torch

from gisd.errors import UserError

FORMAT = "gisd-checkpoint"
VERSION = 1
ZIP_MAGIC = b"PK\x03\x04"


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


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete the temporaries that a kill during `atomic_write_bytes` left in `folder`; returns them."""
    stale = sorted(Path(folder).glob(".*.tmp"))
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


class _WriteErrors:
    """A file wrapper that keeps the OSError of a failed write: torch.save reports a full disk only as
    RuntimeError("unexpected pos …"), and the cause is what a user needs to read."""

    def __init__(self, f):
        self.f, self.error = f, None

    def write(self, data) -> int:
        try:
            return self.f.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def flush(self) -> None:
        self.f.flush()


def _torch_save(data: dict, f) -> None:
    out = _WriteErrors(f)
    try:
        torch.save(data, out)
    except RuntimeError:
        if out.error is not None:
            raise out.error from None
        raise


def save_checkpoint(path: Path, payload: dict) -> None:
    """Write `payload` (plain containers and tensors only) atomically, tagged with the format version.
    A failed write (a full disk) raises its OSError and leaves the previous file at `path` as it was."""
    data = {"format": FORMAT, "version": VERSION, **payload}
    crc = torch.serialization.get_crc32_options()
    torch.serialization.set_crc32_options(True)  # the CRCs are what `load_checkpoint` verifies
    try:
        atomic_write_bytes(path, lambda f: _torch_save(data, f))
    finally:
        torch.serialization.set_crc32_options(crc)


def _first_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0][:160] if lines else type(exc).__name__


def _verify_archive(path: Path) -> None:
    """Refuse a file that is not a whole, intact zip archive, before any of it is unpickled."""
    with open(path, "rb") as f:
        head = f.read(4)
    if len(head) < len(ZIP_MAGIC) and ZIP_MAGIC.startswith(head):
        raise UserError(f"checkpoint {path} is truncated (to {len(head)} bytes)")
    if head != ZIP_MAGIC:
        kind = "a bare pickle" if head[:1] == b"\x80" else "not a torch.save archive"
        raise UserError(f"{path} is not a gisd checkpoint ({kind}); refused without unpickling it")
    try:
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
    except zipfile.BadZipFile as exc:
        raise UserError(
            f"checkpoint {path} is truncated ({_first_line(exc)}: its directory at the end is missing)"
        ) from None
    except (EOFError, OSError, zlib.error, ValueError, NotImplementedError) as exc:
        raise UserError(f"checkpoint {path} is corrupted ({_first_line(exc)})") from None
    if bad is not None:
        raise UserError(f"checkpoint {path} is corrupted (member {bad} does not match its CRC-32)")


def load_checkpoint(path: Path) -> dict:
    """Read a checkpoint without executing code; UserError says whether it is missing, truncated, corrupted,
    unsafe, foreign or of another format version.

    Tensors come back memory-mapped from the file (a replay buffer is not held twice in memory while it is
    restored); copy what must outlive the file.
    """
    path = Path(path)
    if not path.is_file():
        raise UserError(f"checkpoint {path} does not exist")
    _verify_archive(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as exc:
        unsafe = [ln.strip() for ln in str(exc).splitlines() if "GLOBAL" in ln or "Unsupported" in ln]
        if unsafe:
            raise UserError(
                f"checkpoint {path} holds objects that could run code on load; refused ({unsafe[0][:160]})"
            ) from None
        raise UserError(f"checkpoint {path} is corrupted ({_first_line(exc)})") from None
    except Exception as exc:
        # the archive's checks passed, so whatever torch's reader trips on is in the file: RuntimeError, EOFError,
        # BadZipFile, ValueError, OSError, KeyError, TypeError, AttributeError, and the IndexError of an
        # unpickler whose stack a corrupt opcode emptied
        raise UserError(f"checkpoint {path} is corrupted ({_first_line(exc)})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise UserError(f"{path} is not a gisd checkpoint (no {FORMAT!r} tag)")
    if data.get("version") != VERSION:
        raise UserError(
            f"checkpoint {path} has format version {data.get('version')!r}; this gisd reads version {VERSION}"
        )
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


def restore_newest(out: Path, apply) -> Path | None:
    """Continue from the newest checkpoint in `out` that loads and that `apply(state, path)` accepts (it
    raises UserError for one that does not fit), reporting each newer one refused; the checkpoint used, or
    None when there is none yet (a run stopped before its first one starts again from epoch 0)."""
    remove_stale_temporaries(out)
    refused = []
    for path in checkpoint_paths(out):
        try:
            apply(load_checkpoint(path), path)
        except UserError as exc:
            refused.append(str(exc))
            continue
        for reason in refused:
            print(f"warning: {reason}; falling back to the previous checkpoint", file=sys.stderr, flush=True)
        return path
    if refused:
        raise UserError(f"--resume: no usable checkpoint in {out}: " + "; ".join(refused))
    return None


@contextmanager
def writing(path: Path):
    """Report a failed write (a full disk, an unwritable folder) as a one-line UserError naming the file."""
    try:
        yield
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None


def owned(state):
    """A copy of a loaded state whose tensors no longer map the checkpoint file (rotation deletes it)."""
    if isinstance(state, torch.Tensor):
        return state.clone()
    if isinstance(state, dict):
        return {k: owned(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(owned(v) for v in state)
    return state


def rng_state_to(state: dict) -> dict:
    """numpy's PCG64 state as plain ints and strings (it is already; big ints become strings for safe loading)."""
    return {
        "bit_generator": state["bit_generator"],
        "state": str(state["state"]["state"]),
        "inc": str(state["state"]["inc"]),
        "has_uint32": state["has_uint32"],
        "uinteger": state["uinteger"],
    }


def rng_state_from(saved: dict) -> dict:
    return {
        "bit_generator": saved["bit_generator"],
        "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
        "has_uint32": saved["has_uint32"],
        "uinteger": saved["uinteger"],
    }
