"""Typed configuration of a skill-discovery run, its presets, and how it is saved beside every run.

The defaults are METRA's (official code, state-based Ant); a preset changes only what differs.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from gisd.agents.losses import CONSTRAINTS
from gisd.agents.networks import ACTIVATIONS, NETWORK_INITS
from gisd.envs.statistics import SOURCES
from gisd.errors import UserError
from gisd.nn import precision
from gisd.nn.policy import LOG_STDS
from gisd.runs.config import RunConfig, RunSettings, SacSettings, check_positive, check_widths

CHOICES: dict[str, tuple[str, ...]] = {
    "normalize_obs": ("none", "preset", "orbit"),
    "obs_stats": SOURCES,
    "actor_activation": tuple(ACTIVATIONS),
    "init": NETWORK_INITS,
    "log_std": LOG_STDS,
    "eval_skill_draw": ("fresh", "fixed"),
    "constraint": CONSTRAINTS,
    "precision": precision.REQUESTS,
}
"""The valid values of the string fields that name a choice, each read from the module that gives the choice
its meaning where one does (the method's own, `algo` and `policy`, are checked by `gisd.agents.methods`)."""


ARCHITECTURE_FIELDS = ("actor_activation", "init", "log_std", "terminal_last_step", "obs_stats", "eval_skill_draw")
"""Fields that every saved config has since the networks follow METRA's official code; a config without
them was made by networks of another shape, which this version cannot load or continue."""


@dataclass
class EnvSettings:
    """The environment and how its observations are normalised."""

    env: str = "arena"
    """Environment short name (see `gisd.envs.SPECS`), a registered Gymnasium id or `package.module:Class`."""
    normalize_obs: str = "none"
    """`none`, `preset` (METRA's fixed Ant statistics) or `orbit` (the same, averaged over group orbits; the
    equivariant choice, the only normalisation GISD accepts)."""
    obs_stats: str = "official"
    """The statistics behind `preset` and `orbit`: `official` (METRA's `ant_preset` numbers) or `recomputed`
    (random-action rollouts of this environment, `python -m gisd.envs.statistics ENV`)."""


@dataclass
class MethodSettings:
    """The skill-discovery method (`gisd.agents.methods` reads `algo` and `policy`) and its objective."""

    algo: str = "gisd"
    """`metra` (unconstrained φ and SAC) or `gisd` (equivariant φ_F into the Fourier space)."""
    policy: str = "equivariant"
    """GISD's SAC: `equivariant` (actor equivariant, critics invariant), `partial` (PE-SAC gates), `plain`."""
    irreps: str = ""
    """Frequency mask for GISD skills, e.g. `rot1` (empty: the environment's default)."""
    skill_dim: int = 2
    """Latent skill dimension D for METRA (GISD's follows from `irreps`)."""
    # the Lipschitz constraint and its dual variable
    dual_lam_init: float = 30.0
    dual_slack: float = 1e-3
    constraint: str = "mean"
    """`mean` over latent dimensions (METRA's code: ‖Δφ‖² ≤ D) or `sum` (the papers: ‖Δφ‖² ≤ 1)."""
    partial_free_hidden: tuple[int, ...] = (256, 256)
    """PE-SAC: widths of the unconstrained actor and critics (they model only where symmetry breaks)."""
    partial_gate_tolerance: float = 0.1
    """PE-SAC: κ, the gate calls symmetry broken where the free model departs from its group average by more
    than about √κ of the spread of its targets."""


@dataclass
class NetworkSettings:
    """How the networks are built (METRA's official code; GISD's equivariant networks follow the same style)."""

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
    policy_head_scale: float = 0.1
    """The policy's mean and log-std heads start at this multiple of their init (METRA's `xavier_normal_ex`:
    xavier-normal times 0.1; GISD's equivariant heads alike), so an untrained policy acts near zero."""


@dataclass
class ExecutionSettings:
    """Where and how fast the run computes; a resume may change these."""

    threads: int = 0
    """CPU threads of the run: torch's intra-op pool and the Ant batch's MuJoCo workers (0: torch's default
    and the cores this process may use). A sweep sets it to each run's share of the machine."""
    precision: str = "auto"
    """Update-step matmuls: `fp32`, `bf16` (autocast of the actor's and critics' hidden layers; φ, the input
    and output layers, losses and weights stay float32), or `auto`: bf16 only on hardware with bf16 units and
    once bf16 is measured to learn as fp32 does, else fp32 (`gisd.nn.precision.resolve_precision`; the run's
    provenance.json records which it used and why). bf16 pays off on GPUs and on CPUs with AMX or AVX-512
    BF16; elsewhere it is slower. Acting and evaluation always run in float32."""
    seed_identity: bool = False
    """A seed batch (`--seeds`) computes member by member where a batched kernel would sum or round otherwise,
    so that each seed's metrics are its run's alone, digit for digit, and a seed of a batch resumes alone
    bit for bit (3-10 % slower updates, `benchmarks/bench_seed_identity.py`). False: the plain batched path,
    deterministic on its machine, each seed its run alone up to rounding. Single runs are the same either way."""
    compile: bool = False
    """torch.compile the networks (φ, actor, critics, targets; `nn.Module.compile`, the backward through
    AOTAutograd). Meant for GPUs; on a CPU it was measured slower (`benchmarks/bench_seeds.py --compile`),
    and compiling takes a minute or more, so it is off by default."""


@dataclass
class EvaluationSettings:
    """The periodic evaluation: coverage of `eval_skills` skills and a skill plot, every `eval_every` epochs."""

    eval_skills: int = 48
    eval_at_start: bool = True
    """Evaluate once before any training (the step-0 reference point of every curve)."""
    eval_skill_draw: str = "fresh"
    """`fresh`: new skills from the prior at every evaluation (METRA's); `fixed`: the same skills every time
    (lower-variance curves)."""


SECTIONS = {
    "env": EnvSettings,
    "method": MethodSettings,
    "sac": SacSettings,
    "networks": NetworkSettings,
    "run": RunSettings,
    "evaluation": EvaluationSettings,
    "execution": ExecutionSettings,
}
"""The config's parts: a downstream run shares `sac` and `run` (`gisd.runs.config`); config.json is flat."""


@dataclass
class Config(EvaluationSettings, ExecutionSettings, NetworkSettings, MethodSettings, EnvSettings, RunConfig):
    """Everything that defines a skill-discovery run, in the sections of `SECTIONS`. Saved as `config.json`
    in the run folder. The defaults are METRA's (official code, state-based Ant)."""

    before_fields: ClassVar[dict] = {**RunConfig.before_fields, "policy_head_scale": 1.0, "seed_identity": True}

    def validate(self) -> None:
        """UserError naming the first field that is out of its range."""
        from gisd.agents.methods import method_of
        from gisd.envs import env_id

        try:
            env_id(self.env)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        method_of(self).check(self)
        self.validate_run()
        self.validate_sac()
        self._check_choices()
        self._check_method()

    def _check_choices(self) -> None:
        for name, valid in CHOICES.items():
            if getattr(self, name) not in valid:
                raise UserError(f"unknown {name} {getattr(self, name)!r}; valid: {', '.join(valid)}")
        for name in ("terminal_last_step", "eval_at_start", "compile"):
            if not isinstance(getattr(self, name), bool):
                raise UserError(f"{name} must be true or false, got {getattr(self, name)!r}")

    def _check_method(self) -> None:
        check_positive(self, ("skill_dim", "eval_skills"))
        check_widths(self, "partial_free_hidden")
        if self.threads < 0:
            raise UserError(f"threads must be >= 0 (0: all usable cores), got {self.threads}")
        for name in ("dual_lam_init", "dual_slack", "partial_gate_tolerance", "policy_head_scale"):
            if not math.isfinite(getattr(self, name)):
                raise UserError(f"{name} must be a finite number, got {getattr(self, name)}")
        if not self.dual_lam_init > 0:
            raise UserError(f"dual_lam_init must be > 0, got {self.dual_lam_init}")
        if not self.policy_head_scale > 0:
            raise UserError(f"policy_head_scale must be > 0, got {self.policy_head_scale}")
        if self.dual_slack < 0:
            raise UserError(f"dual_slack must be >= 0, got {self.dual_slack}")

    # ---------------------------------------------------------------- saving
    @classmethod
    def from_dict(cls, d: dict) -> "Config":
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise UserError(f"unknown config field(s) {unknown}; the fields are {field_list()}")
        older = [name for name in ARCHITECTURE_FIELDS if name not in d]
        if older:
            raise UserError(
                f"the config predates METRA's official networks (it has no {', '.join(older)}): its "
                f"checkpoints do not fit this version's networks; train the run again"
            )
        return super().from_dict(d)

    @classmethod
    def load(cls, path: Path) -> "Config":
        try:
            return super().load(path)
        except UserError as exc:
            if str(path) in str(exc):
                raise
            raise UserError(f"{path}: {exc}") from None


def field_list() -> str:
    """The config's fields by section, for messages."""
    return "; ".join(
        f"{name}: {', '.join(f.name for f in dataclasses.fields(part))}" for name, part in SECTIONS.items()
    )


_PRESETS: dict[str, dict] = {}


def _presets() -> dict[str, dict]:
    """Every preset by name, read from the environments' specs (`gisd.envs.spec.EnvSpec`) at the first call:
    `<env>-metra` and `<env>-gisd` set the spec's `preset` fields, `algo` and the method's own (`EnvSpec.metra`,
    `EnvSpec.gisd`), `<env>-<key>` the `preset` fields and those of `EnvSpec.more_presets[key]`."""
    if not _PRESETS:
        from gisd.envs import SPECS

        for spec in (s for s in SPECS.values() if s.preset is not None):
            for algo, own in (("metra", spec.metra), ("gisd", spec.gisd)):
                _PRESETS[f"{spec.name}-{algo}"] = {"env": spec.name, **spec.preset, "algo": algo, **own}
            for key, own in spec.more_presets.items():
                _PRESETS[f"{spec.name}-{key}"] = {"env": spec.name, **spec.preset, **own}
    return _PRESETS


def __getattr__(name: str):
    # PRESETS is built from the specs at its first use, so that importing the configuration stays light
    if name == "PRESETS":
        return _presets()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def preset(name: str) -> Config:
    if name not in _presets():
        raise UserError(f"unknown preset {name!r}; valid: {', '.join(_presets())}")
    return Config(**_presets()[name])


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
    return name if name in _presets() else None
