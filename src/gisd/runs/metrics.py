"""A run's metrics: metrics.csv, one row per epoch, and the same numbers as TensorBoard scalars (tb/) and, with
`--track`, a tracker's (`gisd.runs.trackers`).

Each row is on disk (fsync) before the checkpoint that counts it. A resumed run drops the rows written after
its checkpoint (`MetricsLog.truncate_after`) and the TensorBoard events past it (`event_writer`'s purge), so
that no epoch is lost or logged twice.
"""

from __future__ import annotations

import csv
import io
import os
from contextlib import contextmanager, suppress
from pathlib import Path

from gisd.errors import UserError
from gisd.runs import trackers
from gisd.runs.checkpoint import atomic_write_text, writing


class MetricsLog:
    """metrics.csv with the columns `fields`; reading needs no columns (they come from the header).

    A last row cut short by a kill or a full disk is left out when reading.
    """

    def __init__(self, path: Path, fields: list[str] | tuple[str, ...] = ()):
        self.path = Path(path)
        self.fields = list(fields)

    def start(self) -> None:
        """A fresh metrics.csv: the header only."""
        self._rewrite([])

    def truncate_after(self, epoch: int) -> None:
        """Keep the rows of epochs 1..`epoch` (rewritten atomically, so a kill here loses nothing)."""
        if self.path.exists():
            self._rewrite([r for r in self.read() if r["epoch"] <= epoch])

    def _rewrite(self, rows: list[dict]) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=self.fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
        with writing(self.path):
            atomic_write_text(self.path, buf.getvalue())

    def read(self) -> list[dict]:
        """The rows, epoch as an int; a last row cut short by a kill or a full disk is left out."""
        try:
            with open(self.path, newline="") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read {self.path}: {getattr(exc, 'strerror', None) or exc}") from None
        lines = text.splitlines(keepends=True)
        if lines and not text.endswith("\n"):
            lines = lines[:-1]
        rows = []
        for n, r in enumerate(csv.DictReader(lines), start=2):
            try:
                r["epoch"] = int(r["epoch"])
            except (KeyError, TypeError, ValueError):
                raise UserError(f"{self.path}, line {n}: not a metrics row (no epoch number)") from None
            rows.append(r)
        return rows

    def last_row(self, counts: tuple[str, ...] = ("epoch", "env_steps")) -> dict:
        """The last row, the `counts` columns as ints, the others as floats, empty cells left out ({} if none)."""
        rows = self.read() if self.path.exists() else []
        out: dict = {}
        for key, v in rows[-1].items() if rows else ():
            with suppress(TypeError, ValueError):
                out[key] = int(v) if key in counts else float(v)
        return out

    def append(self, row: dict) -> None:
        new = not self.path.exists() or self.path.stat().st_size == 0
        with writing(self.path), open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: ("" if row.get(k) is None else row[k]) for k in self.fields})
            f.flush()
            os.fsync(f.fileno())  # on disk before the checkpoint that counts it


@contextmanager
def event_writer(out: Path, resumed_at: int | None):
    """TensorBoard's writer for the run folder `out`. A run resumed from the checkpoint at env step
    `resumed_at` drops the events logged after it (the epochs it is about to redo). Closed on the way out;
    on an error, a failing close does not hide the error."""
    from torch.utils.tensorboard import SummaryWriter

    with writing(out / "tb"):
        writer = SummaryWriter(str(out / "tb"), purge_step=None if resumed_at is None else resumed_at + 1)
    try:
        yield writer
    except BaseException:
        with suppress(OSError):
            writer.close()
        raise
    with writing(out / "tb"):
        writer.close()


def scalars(row: dict) -> dict:
    """The numbers of a metrics row that are logged as scalars (the counters are their x axes)."""
    return {k: v for k, v in row.items() if isinstance(v, (int, float)) and k not in ("epoch", "env_steps")}


def log_scalars(writer, out: Path, row: dict) -> None:
    """The numbers of a metrics row in TensorBoard, at the row's env step, and to the run's tracker if one is
    open (`gisd.runs.trackers`: --track)."""
    numbers = scalars(row)
    with writing(out / "tb"):
        for k, v in numbers.items():
            writer.add_scalar(k, v, row["env_steps"])
    trackers.log_row(out, row["env_steps"], numbers)
