"""Finding and reading the runs a report compares: run folders, their metrics, orbit results, downstream
returns and step budgets.

A run folder is a folder with config.json and metrics.csv. Runs are grouped by method, (env, algo) for
METRA and (env, algo, policy) for GISD (`run_label`).
"""

from __future__ import annotations

import csv
import json
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

from gisd.errors import UserError
from gisd.evaluation.evaluate import EVAL_DIR, method_name
from gisd.evaluation.report_format import relative
from gisd.training.config import Config


def is_run_folder(folder: Path) -> bool:
    """config.json that reads as a skill-discovery Config, and metrics.csv."""
    return read_config(folder) is not None and (folder / "metrics.csv").is_file()


def read_config(folder: Path) -> Config | None:
    try:
        return Config.load(Path(folder) / "config.json")
    except (UserError, OSError, TypeError):
        return None


def find_runs(root) -> list[Path]:
    """Every run folder at or below `root`, sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise UserError(f"{root} is not a folder" if root.exists() else f"folder {root} does not exist")
    candidates = {p.parent for p in root.glob("**/config.json")}
    runs = sorted(p for p in candidates if is_run_folder(p) and not p.name.startswith("downstream"))
    for folder in sorted(candidates - set(runs)):
        if (folder / "metrics.csv").is_file() and not folder.name.startswith("downstream"):
            # a run this version cannot read (e.g. made by networks of another shape) is left out, and said so
            try:
                Config.load(folder / "config.json")
            except UserError as exc:
                print(f"warning: left out {folder}: {exc}", file=sys.stderr)
    return runs


def read_metrics(folder: Path) -> list[dict]:
    """The rows of folder/metrics.csv (a run's or a downstream task's); a last line cut by a kill is dropped."""
    text = (Path(folder) / "metrics.csv").read_text()
    lines = text.splitlines(keepends=True)
    if lines and not text.endswith("\n"):
        lines = lines[:-1]
    return list(csv.DictReader(lines))


def metric_series(run: Path, column: str) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, values) of the rows of metrics.csv where `column` (and env_steps) hold numbers."""
    xs, ys = [], []
    for row in read_metrics(run):
        try:
            x, y = float(row.get("env_steps") or "nan"), float(row.get(column) or "nan")
        except ValueError:
            continue
        if np.isfinite(x) and np.isfinite(y):
            xs.append(x)
            ys.append(y)
    return np.asarray(xs), np.asarray(ys)


def run_label(cfg: Config) -> str:
    """The group a run belongs to: `<env> <method>`, e.g. `ant metra`, `ant gisd-partial`."""
    return f"{cfg.env} {method_name(cfg)}"


def group_runs(run_dirs, label: Callable[[Config], str] = run_label) -> dict[str, list[Path]]:
    groups: dict[str, list[Path]] = defaultdict(list)
    for run in run_dirs:
        cfg = read_config(Path(run))
        if cfg is None:
            raise UserError(f"{run} is not a run folder (no readable config.json)")
        groups[label(cfg)].append(Path(run))
    return dict(sorted(groups.items()))


# ------------------------------------------------------------------ per-run numbers
def final_value(run: Path, column: str) -> tuple[float, float] | None:
    """(env_steps, value) of the last row where `column` has a value."""
    x, y = metric_series(run, column)
    return (float(x[-1]), float(y[-1])) if len(x) else None


TRANSFER_FILE = "transfer.json"
"""A downstream run's final evaluation (`gisd.downstream.transfer.evaluate_transfer`), in RUN/downstream*/."""


def read_transfer(run: Path) -> dict | None:
    """What the downstream evaluations inside a run folder (RUN/downstream*/transfer.json) say of its skills.

    {"everywhere": {"return", "random_skill", "stand_still", "over_random_skill"}}: the mean returns on
    unrestricted goals of the high level trained on every goal (`trained_on` "all") and of the two references on
    the same episodes, and return − random_skill;
    {"transfer": {"trained_on", "return_trained", "return_images", "gap"}}: of the high level trained on one
    quadrant, its mean return there, on the quadrant's images under the group, and images − trained. A key is
    missing where the run has no such evaluation; None where it has neither.

    :raises UserError: a transfer.json that does not read as one, or two evaluations of one kind in one run
        (which of them a report should count is then the user's choice).
    """
    found: dict[str, tuple[Path, dict]] = {}
    for path in sorted(Path(run).glob(f"downstream*/{TRANSFER_FILE}")):
        try:
            data = json.loads(path.read_text())
            kind, numbers = _transfer_numbers(data)
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise UserError(f"{path} does not read as a downstream evaluation ({type(exc).__name__}: {exc})") from None
        if kind in found:
            raise UserError(
                f"{run} has two downstream evaluations trained on "
                f"{'every goal' if kind == 'everywhere' else 'one quadrant'}: {found[kind][0]} and {path}; "
                "move one out of the run folder"
            )
        found[kind] = (path, numbers)
    return {kind: numbers for kind, (_, numbers) in found.items()} or None


def _transfer_numbers(data: dict) -> tuple[str, dict]:
    if data["trained_on"] == "all":
        every = data["quadrants"]["all"]
        policy, random_skill = float(every["return"]), float(every["random_skill"]["return"])
        return "everywhere", {
            "return": policy,
            "random_skill": random_skill,
            "stand_still": float(every["stand_still"]["return"]),
            "over_random_skill": policy - random_skill,
        }
    test = data["orbit_test"]
    trained, images = float(test["return_trained"]), test["return_images"]
    images = None if images is None else float(images)
    return "transfer", {
        "trained_on": data["trained_on"],
        "return_trained": trained,
        "return_images": images,
        "gap": None if images is None else images - trained,
    }


def read_orbit(run: Path) -> dict | None:
    path = Path(run) / EVAL_DIR / "orbit.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def find_downstream(root: Path, runs: list[Path]) -> dict[str, dict[str, float]]:
    """{task folder name: {run path or the folder itself: final return}} from DIR/**/downstream*/metrics.csv.

    A downstream folder belongs to the run folder it lies in, or to the run its config.json names
    (any string value that is the path of a run folder found here); otherwise it is listed on its own.
    """
    by_path = {r.resolve(): r for r in runs}
    found: dict[str, dict[str, float]] = defaultdict(dict)
    for metrics in sorted(Path(root).glob("**/downstream*/metrics.csv")):
        folder = metrics.parent
        returns = metric_series(folder, "return")[1]
        if not returns.size:
            continue
        owner = next((by_path[p] for p in folder.resolve().parents if p in by_path), None)
        if owner is None:
            owner = _named_run(folder, by_path)
        found[folder.name][str(owner if owner is not None else folder)] = float(returns[-1])
    return dict(found)


def _named_run(folder: Path, by_path: dict) -> Path | None:
    try:
        cfg = json.loads((folder / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    for value in cfg.values() if isinstance(cfg, dict) else []:
        if isinstance(value, str):
            for base in (folder, Path.cwd()):
                p = (base / value).resolve() if not Path(value).is_absolute() else Path(value).resolve()
                if p in by_path:
                    return by_path[p]
    return None


# ------------------------------------------------------------------ step budgets
def step_budget(run: Path) -> tuple[int, float, float]:
    """(config `steps`, the last env_steps in metrics.csv, the env steps of one epoch there; 0 when unknown)."""
    steps = []
    for row in read_metrics(run):
        try:
            steps.append(float(row.get("env_steps") or "nan"))
        except ValueError:
            continue
    steps = np.unique([x for x in steps if np.isfinite(x)])
    epoch = float(np.median(np.diff(steps))) if steps.size > 1 else 0.0
    return read_config(run).steps, float(steps[-1]) if steps.size else 0.0, epoch


def check_step_budgets(groups: dict[str, list[Path]], root: Path) -> None:
    """UserError, naming the runs and their budgets, when the runs of one method on one environment were
    given different `steps` or stopped more than one epoch apart: their seeds do not estimate one quantity."""
    for label, runs in groups.items():
        budgets = [(run, *step_budget(run)) for run in runs]
        reached = [b[2] for b in budgets]
        if len({b[1] for b in budgets}) > 1 or max(reached) - min(reached) > max(b[3] for b in budgets):
            named = ", ".join(f"{relative(r, root)} (steps {s:,}, reached {x:,.0f})" for r, s, x, _ in budgets)
            raise UserError(
                f"{label}: runs with different step budgets cannot be compared as seeds of one method: "
                f"{named}; report them from separate folders"
            )
