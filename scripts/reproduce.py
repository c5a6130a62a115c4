"""Re-run the committed short result in docs/results/reproduce/ and check that it is bit-identical.

    .venv/bin/python scripts/reproduce.py            # retrain into a temporary folder and compare: exit 0 "bit-identical", else 1
    .venv/bin/python scripts/reproduce.py --update   # regenerate the committed result for this CPU with the installed code

The run is `COMMAND` (a 4,800-step GISD run on the arena, evaluated every epoch), on the CPU with one
thread, so that float summation order is fixed. Its metrics.csv is compared with the committed one cell by
cell as text, that is byte for byte once the timing columns (sps, wall_time) are set aside; the first
differing row and column are printed. A rerun that differs is kept for inspection, and the versions,
commit and threads in which its provenance.json differs from the committed one are listed: a bit-level
difference means another code path, another library version or another CPU's kernels.

torch picks its CPU kernels by the vector instruction set (`cpu_capability` in provenance.json: AVX2,
AVX512, ...), and kernels for another set sum in another order, so a result is bit-identical only among CPUs
of one capability. The committed result for a capability is docs/results/reproduce/<capability>/; the check
compares with the one for this machine's capability and falls back to docs/results/reproduce/ itself (made
before the capability was recorded), saying so.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from itertools import zip_longest
from pathlib import Path

from gisd.runs import provenance

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "results" / "reproduce"
COMMAND = [
    "gisd",
    "train",
    "--preset",
    "arena-gisd",
    "--steps",
    "4800",
    "--seed",
    "0",
    "--device",
    "cpu",
    "--set",
    "threads=1",
    "eval_every=1",
    # the run was made before METRA's head scale and tanh correction became the defaults, and while the arena
    # presets used nn.Linear's init: it keeps its own
    "policy_head_scale=1",
    "tanh_correction=exact",
    "init=torch",
    "--no-progress",
]
TIMING_COLUMNS = ("sps", "wall_time")
COMMITTED = ("metrics.csv", "config.json", "provenance.json")
# BLAS and OpenMP pools are sized from these before torch starts; one thread keeps every reduction in one order
ONE_THREAD = {var: "1" for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


@dataclass(frozen=True)
class Difference:
    """The first cell where two metrics files disagree.

    :ivar line: the line of the file (1: the header).
    :ivar column: the column's name (or its position, past the header's columns).
    :ivar expected: the committed cell, None where the committed file has no such cell.
    :ivar actual: the rerun's cell, None where the rerun has no such cell.
    :ivar epoch: the row's epoch, as the committed file (or, for a row only the rerun has, the rerun) writes it.
    """

    line: int
    column: str
    expected: str | None
    actual: str | None
    epoch: str | None = None

    def __str__(self) -> str:
        where = (
            "the header"
            if self.line == 1
            else f"row {self.line - 1}" + (f" (epoch {self.epoch})" if self.epoch else "")
        )
        return (
            f"first difference at line {self.line}, {where}, column {self.column}: "
            f"committed {_shown(self.expected)}, rerun {_shown(self.actual)}"
        )


def _shown(cell: str | None) -> str:
    return "(missing)" if cell is None else repr(cell)


def _joined(row: list[str] | None) -> str | None:
    return None if row is None else ",".join(row)


def first_difference(expected: str, actual: str, ignore=TIMING_COLUMNS) -> Difference | None:
    """The first cell, row by row and left to right, where the CSV text `actual` differs from `expected`
    (cells compared as text, so a change in the last printed digit counts), the columns `ignore` aside;
    None when they agree. A header that differs, or a row missing or extra, is a difference too."""
    want, got = list(csv.reader(io.StringIO(expected))), list(csv.reader(io.StringIO(actual)))
    header = want[0] if want else []
    for line, (a, b) in enumerate(zip_longest(want, got), start=1):
        if a is None or b is None:
            present = a or b
            return Difference(line, "(whole row)", _joined(a), _joined(b), epoch=present[0] if present else None)
        for i, (x, y) in enumerate(zip_longest(a, b)):
            name = header[i] if i < len(header) else f"#{i + 1}"
            if x != y and (line == 1 or name not in ignore):  # a renamed timing column is a difference
                return Difference(line, name, x, y, epoch=None if line == 1 else a[0])
    return None


def provenance_changes(committed: dict | None, rerun: dict | None) -> list[str]:
    """What the rerun's provenance.json says differently from the committed one (the time of day aside)."""
    if not committed or not rerun:
        return ["no provenance.json to compare"]
    keys = [k for k in {**committed, **rerun} if k not in ("recorded_at", "resumes")]
    return [
        f"{k}: {committed.get(k)!r} committed, {rerun.get(k)!r} here" for k in keys if committed.get(k) != rerun.get(k)
    ]


def reference_for(capability: str, root: Path = REFERENCE) -> Path:
    """The committed result for CPUs of `capability` (root/<capability>/), else root itself."""
    folder = root / capability
    return folder if (folder / "metrics.csv").is_file() else root


def train(out: Path) -> None:
    """Run `COMMAND` into `out` with this interpreter's gisd, one thread."""
    argv = [sys.executable, "-m", "gisd.cli", *COMMAND[1:], "--out", str(out)]
    subprocess.run(argv, env={**os.environ, **ONE_THREAD}, check=True, stdout=subprocess.DEVNULL)


def _json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def check(reference: Path | None = None, rerun: Callable[[Path], None] = train) -> int:
    """Retrain into a temporary folder and compare with `reference` (default: the committed result for this
    CPU's capability): 0 when bit-identical, else 1."""
    if reference is None:
        capability = provenance.cpu_capability()
        reference = reference_for(capability)
        if reference == REFERENCE:
            print(
                f"no committed result for {capability} CPUs: comparing with {reference}, whose provenance names no CPU"
            )
    expected = (reference / "metrics.csv").read_text()
    folder = Path(tempfile.mkdtemp(prefix="gisd-reproduce-"))
    out = folder / "run"
    print(f"retraining: {shlex.join(COMMAND)} --out {out}", flush=True)
    try:
        rerun(out)
    except subprocess.CalledProcessError as exc:
        print(f"not reproduced: the rerun failed with exit code {exc.returncode}; its folder is {out}")
        return 1
    committed_cfg, rerun_cfg = _json(reference / "config.json"), _json(out / "config.json")
    if committed_cfg is not None and rerun_cfg is not None and committed_cfg != rerun_cfg:
        # a field added with its old behaviour as default changes the file, not the run; the metrics decide
        changed = sorted(k for k in {*committed_cfg, *rerun_cfg} if committed_cfg.get(k) != rerun_cfg.get(k))
        print(f"note: the resolved config differs from the committed one in {', '.join(changed)}")
    difference = first_difference(expected, (out / "metrics.csv").read_text())
    if difference is None:
        shutil.rmtree(folder, ignore_errors=True)
        print(f"bit-identical: {reference / 'metrics.csv'} (all but {', '.join(TIMING_COLUMNS)})")
        return 0
    print(f"not bit-identical: {difference}")
    changes = provenance_changes(_json(reference / "provenance.json"), _json(out / "provenance.json"))
    print("provenance: " + ("; ".join(changes) if changes else "the same commit, versions, platform and threads"))
    print(f"the rerun is kept in {out}")
    return 1


def update(reference: Path | None = None, rerun: Callable[[Path], None] = train) -> int:
    """Retrain and replace the committed result (its files and command.txt) with the new run's; by default
    the result for this CPU's capability, docs/results/reproduce/<capability>/."""
    reference = REFERENCE / provenance.cpu_capability() if reference is None else reference
    with tempfile.TemporaryDirectory(prefix="gisd-reproduce-") as tmp:
        out = Path(tmp) / "run"
        rerun(out)
        reference.mkdir(parents=True, exist_ok=True)
        for name in COMMITTED:
            shutil.copyfile(out / name, reference / name)
    (reference / "command.txt").write_text(shlex.join(COMMAND) + "\n")
    print(f"wrote {', '.join(COMMITTED)} and command.txt in {reference}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--update", action="store_true", help="regenerate the committed result instead of checking it")
    args = parser.parse_args(argv)
    return update() if args.update else check()


if __name__ == "__main__":
    sys.exit(main())
