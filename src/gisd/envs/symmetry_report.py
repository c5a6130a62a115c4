"""What `gisd.envs.checker.check_symmetry` finds: an error per check, group element and named part of the state,
with the report that prints and saves them."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

CHECKS = {
    "step state": "|step(g·s, g·a) − g·step(s, a)| on the next state",
    "step observation": "|obs(step(g·s, g·a)) − g·obs(step(s, a))|",
    "step reward": "|r(g·s, g·a) − r(s, a)|, and 1 where termination differs",
    "observation": "|obs(g·s) − g·obs(s)|",
    "reset": "Kolmogorov–Smirnov distance between s₀ and g·s₀ per state coordinate",
}
PER_INDEX_LIMIT = 64  # unnamed vectors up to this size are reported index by index


@dataclass(frozen=True)
class GroupError:
    """The error of one check, for one group element, over one named group of indices.

    `max` and `median` are over samples of the largest error within the group (for "reset": over the
    group's coordinates of the KS distance); `mean` is over samples and indices (a mean pixel error for
    images); `worst_index` is the index where `max` occurred.
    """

    check: str
    element: str
    group: str
    indices: tuple[int, ...]
    max: float
    median: float
    mean: float
    worst_index: int
    tol: float
    mean_tol: float | None = None

    @property
    def ok(self) -> bool:
        return bool(self.max <= self.tol and (self.mean_tol is None or self.mean <= self.mean_tol))

    def describe(self) -> str:
        where = f"{self.check}: element {self.element}, {self.group!r} (indices {_index_list(self.indices)}): "
        if self.max > self.tol:
            return where + f"max {self.max:.3g} > tol {self.tol:.3g}, worst at index {self.worst_index}"
        return where + f"mean {self.mean:.3g} > mean tol {self.mean_tol:.3g}"


@dataclass
class SymmetryReport:
    """Everything `check_symmetry` measured; `ok` when every error is within its tolerance."""

    env: str
    group: str
    elements: list[str]
    samples: int
    reset_samples: int
    seed: int
    errors: list[GroupError] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(e.ok for e in self.errors)

    @property
    def failures(self) -> list[GroupError]:
        return [e for e in self.errors if not e.ok]

    @property
    def failing_elements(self) -> list[str]:
        bad = {e.element for e in self.failures}
        return [g for g in self.elements if g in bad]

    def max_error(self, check: str, element: str | None = None) -> float:
        """The largest error of a check (over all groups), for one element or all."""
        vals = [e.max for e in self.errors if e.check == check and (element is None or e.element == element)]
        if not vals:
            raise KeyError(f"no {check!r} errors in the report{'' if element is None else f' for element {element}'}")
        return float(max(vals))

    def to_dict(self) -> dict:
        return {
            "env": self.env,
            "group": self.group,
            "elements": self.elements,
            "samples": self.samples,
            "reset_samples": self.reset_samples,
            "seed": self.seed,
            "ok": self.ok,
            "checks": CHECKS,
            "errors": [asdict(e) | {"indices": list(e.indices), "ok": e.ok} for e in self.errors],
            "failures": [e.describe() for e in self.failures],
        }

    def format(self) -> str:
        lines = [
            f"{self.env}: {self.group} symmetry, {self.samples} transitions from random rollouts "
            f"and {self.reset_samples} resets (seed {self.seed})"
        ]
        for check, what in CHECKS.items():
            rows = [e for e in self.errors if e.check == check]
            if not rows:
                continue
            tols = sorted({e.tol for e in rows})
            tol = ", ".join(f"{t:.3g}" for t in tols)
            lines.append("")
            lines.append(f"{check}: {what}; max / median (tol {tol})")
            elements = [g for g in self.elements if any(e.element == g for e in rows)]
            groups = list(dict.fromkeys(e.group for e in rows))
            width = max(len(g) for g in groups + ["group"]) + 2
            lines.append(("  " + "group".ljust(width) + "".join(g.ljust(20) for g in elements)).rstrip())
            cell = {(e.group, e.element): e for e in rows}
            for grp in groups:
                out = "  " + grp.ljust(width)
                for g in elements:
                    e = cell.get((grp, g))
                    text = "" if e is None else f"{e.max:.2g} / {e.median:.2g}" + ("" if e.ok else " !")
                    out += text.ljust(20)
                lines.append(out.rstrip())
        lines.append("")
        if self.ok:
            lines.append(f"OK: every element of {self.group} within tolerance")
        else:
            lines.append(f"FAILED for element(s) {', '.join(self.failing_elements)}:")
            lines += ["  " + e.describe() for e in self.failures]
        return "\n".join(lines)


def _index_list(indices: tuple[int, ...]) -> str:
    if len(indices) > 8 and list(indices) == list(range(indices[0], indices[-1] + 1)):
        return f"{indices[0]}..{indices[-1]}"
    return ", ".join(map(str, indices))


# ---------------------------------------------------------------------- the environment, through its public API
