"""Typed configuration of a skill-discovery run, its presets, and how it is saved beside every run.

The defaults are METRA's (official code, state-based Ant); a preset changes only what differs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

from gisd.errors import UserError

CHOICES: dict[str, tuple[str, ...]] = {
    "normalize_obs": ("none", "preset", "orbit"),
    "obs_stats": ("official", "recomputed"),
    "actor_activation": ("tanh", "relu"),
    "init": ("xavier", "torch"),
    "log_std": ("clamp", "squash"),
    "eval_skill_draw": ("fresh", "fixed"),
}
"""The valid values of the string fields that name a choice (the method's own are checked beside them)."""


ARCHITECTURE_FIELDS = ("actor_activation", "init", "log_std", "terminal_last_step", "obs_stats", "eval_skill_draw")
"""Fields that every saved config has since the networks follow METRA's official code; a config without
them was made by networks of another shape, which this version cannot load or continue."""


POSITIVE_COUNTS = (
    "steps",
    "num_envs",
    "grad_steps",
    "batch_size",
    "buffer_size",
    "skill_dim",
    "eval_every",
    "eval_skills",
    "checkpoint_every",
    "keep_checkpoints",
)
FINITE_NUMBERS = (
    "lr",
    "tau",
    "alpha_init",
    "dual_lam_init",
    "dual_slack",
    "target_entropy_scale",
    "partial_gate_tolerance",
)


@dataclass
class Config:
    """Everything that defines a run. Saved as `config.json` in the run folder."""

    env: str = "arena"
    """Environment short name (see `gisd.envs.ENVS`)."""
    algo: str = "gisd"
    """`metra` (unconstrained φ and SAC) or `gisd` (equivariant φ_F into the Fourier space)."""
    policy: str = "equivariant"
    """GISD's SAC: `equivariant` (actor equivariant, critics invariant), `partial` (PE-SAC gates), `plain`."""
    irreps: str = ""
    """Frequency mask for GISD skills, e.g. `rot1` (empty: the environment's default)."""
    skill_dim: int = 2
    """Latent skill dimension D for METRA (GISD's follows from `irreps`)."""
    steps: int = 200_000
    """Total environment steps."""
    seed: int = 0
    device: str = "auto"
    """`auto` (CUDA when present), `cpu`, `cuda`, `cuda:1`, …"""
    threads: int = 0
    """CPU threads of the run: torch's intra-op pool and the Ant batch's MuJoCo workers (0: torch's default
    and the cores this process may use). A sweep sets it to each run's share of the machine."""
    precision: str = "fp32"
    """Update-step matmuls: `fp32`, or `bf16` (autocast of the actor's and critics' hidden layers; φ, the
    input and output layers, losses and weights stay float32). bf16 pays off on GPUs and on CPUs with AMX
    or AVX-512 BF16; elsewhere it is slower. Acting and evaluation always run in float32."""
    compile: bool = False
    """torch.compile the networks (φ, actor, critics, targets; `nn.Module.compile`, the backward through
    AOTAutograd). Meant for GPUs; on a CPU it was measured slower (`benchmarks/bench_seeds.py --compile`),
    and compiling takes a minute or more, so it is off by default."""

    # collection: 8 trajectories of one episode each, then `grad_steps` updates (METRA: 1,600 steps : 50 updates)
    num_envs: int = 8
    grad_steps: int = 50
    learning_starts: int = 10_000
    buffer_size: int = 1_000_000

    # networks and optimisation (METRA: 2×1024 MLPs, Adam 1e-4 everywhere, batch 256)
    hidden: tuple[int, ...] = (1024, 1024)
    lr: float = 1e-4
    batch_size: int = 256
    discount: float = 0.99
    tau: float = 5e-3
    alpha_init: float = 0.01
    target_entropy_scale: float = 0.5
    """Target entropy = -scale · |A| (METRA: -|A|/2)."""

    # the Lipschitz constraint and its dual variable
    dual_lam_init: float = 30.0
    dual_slack: float = 1e-3
    constraint: str = "mean"
    """`mean` over latent dimensions (METRA's code: ‖Δφ‖² ≤ D) or `sum` (the papers: ‖Δφ‖² ≤ 1)."""
    normalize_obs: str = "none"
    """`none`, `preset` (METRA's fixed Ant statistics) or `orbit` (the same, averaged over group orbits; the
    equivariant choice, the only normalisation GISD accepts)."""
    obs_stats: str = "official"
    """The statistics behind `preset` and `orbit`: `official` (METRA's `ant_preset` numbers) or `recomputed`
    (random-action rollouts of this environment, `python -m gisd.envs.statistics ENV`)."""

    # how the networks are built (METRA's official code; GISD's equivariant networks follow the same style)
    actor_activation: str = "tanh"
    """The policy's hidden activation: `tanh` (METRA's) or `relu`. φ and the critics use ReLU."""
    init: str = "xavier"
    """`xavier` (METRA's: policy hidden xavier-uniform and heads xavier-normal, φ xavier-uniform, Q
    xavier-normal, zero biases, so log σ starts at 0; in the commutant basis for equivariant layers) or
    `torch` (nn.Linear's default)."""
    log_std: str = "clamp"
    """The policy's log σ: `clamp` to σ ∈ [1e-6, e²] (METRA's) or `squash` smoothly into [−5, 2] by a tanh."""
    terminal_last_step: bool = True
    """Store the last step of every path as terminal (METRA's): its target is r, without the bootstrap."""
    partial_free_hidden: tuple[int, ...] = (256, 256)
    """PE-SAC: widths of the unconstrained actor and critics (they model only where symmetry breaks)."""
    partial_gate_tolerance: float = 0.1
    """PE-SAC: κ, the gate calls symmetry broken where the free model departs from its group average by more
    than about √κ of the spread of its targets."""

    # evaluation, logging, checkpoints
    eval_every: int = 10
    """Evaluate (coverage of `eval_skills` skills, skill plot) every this many epochs."""
    eval_skills: int = 48
    eval_at_start: bool = True
    """Evaluate once before any training (the step-0 reference point of every curve)."""
    eval_skill_draw: str = "fresh"
    """`fresh`: new skills from the prior at every evaluation (METRA's); `fixed`: the same skills every time
    (lower-variance curves)."""
    checkpoint_every: int = 10
    keep_checkpoints: int = 2
    progress: bool = True

    def validate(self) -> None:
        """UserError naming the first field that is out of its range."""
        from gisd.agents.methods import method_of
        from gisd.envs import ENVS, env_id

        if self.env not in ENVS:
            try:
                env_id(self.env)
            except ValueError as exc:
                raise UserError(str(exc)) from None
        method_of(self).check(self)
        self._check_choices()
        self._check_counts()
        self._check_numbers()

    def _check_choices(self) -> None:
        if self.constraint not in ("mean", "sum"):
            raise UserError(f"unknown constraint {self.constraint!r}; valid: mean, sum")
        if self.precision not in ("fp32", "bf16"):
            raise UserError(f"unknown precision {self.precision!r}; valid: fp32, bf16")
        for name, valid in CHOICES.items():
            if getattr(self, name) not in valid:
                raise UserError(f"unknown {name} {getattr(self, name)!r}; valid: {', '.join(valid)}")
        for name in ("terminal_last_step", "eval_at_start", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise UserError(f"{name} must be true or false, got {getattr(self, name)!r}")

    def _check_counts(self) -> None:
        for name in POSITIVE_COUNTS:
            if getattr(self, name) < 1:
                raise UserError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.threads < 0:
            raise UserError(f"threads must be >= 0 (0: all usable cores), got {self.threads}")
        if self.learning_starts < 0:
            raise UserError(f"learning_starts must be >= 0, got {self.learning_starts}")
        for name in ("hidden", "partial_free_hidden"):
            widths = getattr(self, name)
            if not widths or any(h < 1 for h in widths):
                raise UserError(f"{name} must be a non-empty list of positive widths, got {widths}")
        if not 0 <= self.seed < 2**32:
            raise UserError(f"seed must be in [0, 2^32), got {self.seed}")

    def _check_numbers(self) -> None:
        for name in FINITE_NUMBERS:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise UserError(f"{name} must be a finite number, got {value}")
        for name in ("lr", "tau", "alpha_init", "dual_lam_init"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.tau > 1:
            raise UserError(f"tau must be <= 1 (a Polyak rate), got {self.tau}")
        if self.dual_slack < 0:
            raise UserError(f"dual_slack must be >= 0, got {self.dual_slack}")
        if not 0 <= self.discount < 1:
            raise UserError(f"discount must be in [0, 1), got {self.discount}")

    # ---------------------------------------------------------------- saving
    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        d["partial_free_hidden"] = list(self.partial_free_hidden)
        return d

    def save(self, path: Path) -> None:
        from gisd.training.checkpoint import atomic_write_text

        atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def from_dict(cls, d: dict) -> "Config":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise UserError(f"unknown config field(s) {unknown}")
        older = [name for name in ARCHITECTURE_FIELDS if name not in d]
        if older:
            raise UserError(
                f"the config predates METRA's official networks (it has no {', '.join(older)}): its "
                f"checkpoints do not fit this version's networks; train the run again"
            )
        d = dict(d)
        for name in ("hidden", "partial_free_hidden"):
            if name in d:
                d[name] = tuple(d[name])
        return cls(**d)

    @classmethod
    def load(cls, path: Path) -> "Config":
        try:
            d = json.loads(Path(path).read_text())
        except FileNotFoundError:
            raise UserError(f"{path} not found: not a run folder") from None
        except json.JSONDecodeError as exc:
            raise UserError(f"{path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
        try:
            return cls.from_dict(d)
        except UserError as exc:
            raise UserError(f"{path}: {exc}") from None

    def override(self, **changes) -> "Config":
        return dataclasses.replace(self, **changes)


ANT = dict(env="ant", num_envs=8, grad_steps=50, steps=10_000_000, eval_every=10, checkpoint_every=10)
QUADRUPED = dict(
    env="quadruped", num_envs=8, grad_steps=200, buffer_size=300_000, skill_dim=4, steps=6_000_000, eval_every=50
)
# The Quadruped on its 45 proprioceptive numbers: the pixel setting's skills (D = 4) and METRA's state-based update
# ratio, with networks a CPU trains in hours. One torch thread: 256-wide updates gain little from a second, and on
# cores shared with other runs two threads were 5-30x slower.
QUADRUPED_STATE = dict(
    env="quadruped-state",
    num_envs=8,
    grad_steps=50,
    skill_dim=4,
    hidden=(256, 256),
    steps=2_000_000,
    eval_every=10,
    checkpoint_every=10,
    threads=1,
)
# The arena is the laptop-sized benchmark: small networks and a higher update ratio learn in minutes. Its
# unnormalised positions (up to 20) and lr 1e-3 learn faster from nn.Linear's init than from METRA's xavier
# init (20k steps, seed 0: METRA 292 cells against 184, GISD 398 against 199; GISD seed 1: 200 against 204;
# a random policy covers ~184), so both methods start from it here.
ARENA = dict(
    env="arena",
    hidden=(128, 128),
    lr=1e-3,
    num_envs=8,
    grad_steps=50,
    learning_starts=1_600,
    buffer_size=200_000,
    steps=40_000,
    eval_every=5,
    checkpoint_every=10,
    partial_free_hidden=(64, 64),
    init="torch",
)
# The maze is the arena's benchmark grown to branching corridors: the same small networks, a longer run, all of it buffered.
MAZE = dict(ARENA, env="maze", steps=300_000, buffer_size=300_000, eval_every=10)

PRESETS: dict[str, dict] = {
    "ant-metra": dict(ANT, algo="metra", normalize_obs="preset"),
    # METRA's code normalises Ant observations; GISD does the same with the orbit average of those statistics,
    # which keeps it exactly equivariant (docs/results/ant/README.md has the evidence and its limits)
    "ant-gisd": dict(ANT, algo="gisd", policy="partial", irreps="rot1", normalize_obs="orbit"),
    "ant-gisd-paper": dict(ANT, algo="gisd", policy="partial", irreps="rot1"),
    "quadruped-metra": dict(QUADRUPED, algo="metra"),
    "quadruped-gisd": dict(QUADRUPED, algo="gisd", policy="equivariant", irreps="trivial,flip,trivial,flip"),
    "quadruped-state-metra": dict(QUADRUPED_STATE, algo="metra"),
    "quadruped-state-gisd": dict(
        QUADRUPED_STATE, algo="gisd", policy="equivariant", irreps="trivial,flip,trivial,flip"
    ),
    "arena-metra": dict(ARENA, algo="metra"),
    "arena-gisd": dict(ARENA, algo="gisd", policy="equivariant", irreps="rot1"),
    "maze-metra": dict(MAZE, algo="metra"),
    "maze-gisd": dict(MAZE, algo="gisd", policy="equivariant", irreps="rot1"),
}


def preset(name: str) -> Config:
    if name not in PRESETS:
        raise UserError(f"unknown preset {name!r}; valid: {', '.join(PRESETS)}")
    return Config(**PRESETS[name])


def scaled_width(obs_dim: int, group_order: int = 1) -> int:
    """Hidden width for an environment without a preset: 32 per observation number as a power of two in
    [128, 1024] (the arena's 2 numbers give 128, the Ant's 29 METRA's 1024), rounded up to a multiple of |G|
    (an equivariant layer's width is a number of regular fields)."""
    width = min(1024, max(128, 1 << math.ceil(math.log2(max(1, 32 * obs_dim)))))
    return -(-width // group_order) * group_order


def config_for_env(env: str, algo: str, obs_dim: int, group_order: int = 1) -> "Config":
    """The configuration of an environment that has no preset (a user's own): METRA's hyperparameters with
    networks as wide as `scaled_width`, 8 × horizon steps then 50 updates per epoch."""
    width = scaled_width(obs_dim, group_order)
    return Config(
        env=env,
        algo=algo,
        hidden=(width, width),
        partial_free_hidden=(width // 2, width // 2),
        steps=200_000,
        buffer_size=200_000,
        eval_every=10,
        checkpoint_every=10,
    )


def default_preset_for(env: str, algo: str) -> str | None:
    name = f"{env}-{algo}"
    return name if name in PRESETS else None
