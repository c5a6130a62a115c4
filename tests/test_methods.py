"""The methods as types: what METRA and GISD (and GISD's SAC variants) build, and what they refuse."""

from __future__ import annotations

import pytest
import torch

from gisd.agents.methods import (
    Equivariant,
    Gisd,
    Metra,
    Partial,
    Plain,
    build_agent,
    method_named,
    method_of,
    skill_space,
)
from gisd.agents.networks import (
    ACTOR_INPUTS,
    CRITIC_INPUTS,
    EquivariantActor,
    InvariantCritic,
    PlainActor,
    PlainCritic,
    input_representation,
)
from gisd.agents.pe_sac import PartialActor, PartialCritic
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.arena import arena_symmetry
from gisd.errors import UserError
from gisd.groups import direct_sum
from gisd.training.config import preset

SYM = arena_symmetry()


def arena(name: str, **fields):
    return preset(name).override(hidden=(16, 16), partial_free_hidden=(8, 8), **fields)


def agent(cfg):
    torch.manual_seed(0)
    return build_agent(cfg, (2,), 2, SYM, torch.device("cpu"))


def test_a_config_names_its_method():
    assert method_of(arena("arena-metra")) == Metra()
    assert method_of(arena("arena-gisd")) == Gisd(policy=Equivariant())
    assert method_of(arena("arena-gisd", policy="partial")) == Gisd(policy=Partial())
    assert method_of(arena("arena-gisd", policy="plain")) == Gisd(policy=Plain())
    # METRA's SAC is METRA's whatever `policy` says: the field is GISD's
    assert method_of(arena("arena-metra", policy="partial")) == Metra()
    assert method_named("gisd", "partial").policy == Partial()


def test_unknown_method_strings_are_refused_with_the_valid_ones():
    with pytest.raises(UserError, match="unknown algorithm 'diayn'; valid: metra, gisd"):
        method_of(arena("arena-metra", algo="diayn"))
    with pytest.raises(UserError, match="unknown policy 'half'.*equivariant, partial, plain"):
        method_of(arena("arena-gisd", policy="half"))
    with pytest.raises(ValueError, match="METRA's SAC is unconstrained"):
        Metra(policy=Equivariant())


@pytest.mark.parametrize(
    ("method", "phi", "policy", "needs", "variant", "baseline"),
    [
        (Metra(), False, False, False, None, True),
        (Gisd(policy=Equivariant()), True, True, True, "equivariant", False),
        (Gisd(policy=Partial()), True, True, True, "partial", False),
        (Gisd(policy=Plain()), True, False, True, "plain", False),
    ],
)
def test_the_three_differences_are_attributes(method, phi, policy, needs, variant, baseline):
    assert method.equivariant_phi is phi
    assert method.symmetric_policy is policy
    assert method.needs_symmetry is needs
    assert method.variant == variant
    assert method.baseline is baseline


def test_skill_spaces():
    assert skill_space(arena("arena-metra"), SYM) is None
    space = skill_space(arena("arena-gisd"), SYM)
    assert space.dim == 2 and space.representation.size == 2
    assert skill_space(arena("arena-gisd", irreps="trivial,rot1"), SYM).dim == 3
    with pytest.raises(UserError, match="declares a symmetry"):
        skill_space(arena("arena-gisd"), None)
    with pytest.raises(UserError):
        skill_space(arena("arena-gisd", irreps="rot7"), SYM)


def test_gisd_refuses_metras_normalisation():
    Metra().check(arena("arena-metra", normalize_obs="preset"))
    with pytest.raises(UserError, match="breaks GISD's equivariance"):
        Gisd().check(arena("arena-gisd", normalize_obs="preset"))
    with pytest.raises(UserError, match="breaks GISD's equivariance"):
        arena("arena-gisd", normalize_obs="preset").validate()


@pytest.mark.parametrize(
    ("name", "fields", "actor", "critic"),
    [
        ("arena-metra", {}, PlainActor, PlainCritic),
        ("arena-gisd", {}, EquivariantActor, InvariantCritic),
        ("arena-gisd", {"policy": "partial"}, PartialActor, PartialCritic),
        ("arena-gisd", {"policy": "plain"}, PlainActor, PlainCritic),
    ],
)
def test_each_method_builds_its_networks(name, fields, actor, critic):
    a = agent(arena(name, **fields))
    assert type(a.actor.head) is actor
    assert type(a.critic.head) is critic
    # φ is equivariant exactly when the method is GISD
    errors = agent_symmetry_errors(a, SYM, SYM.skill_space.representation, _batch())
    assert (errors["phi"] < 1e-5) is (name == "arena-gisd")


def test_symmetric_networks_are_symmetric():
    """Equivariant SAC exactly; PE-SAC to about its closed gate (1e-4): it starts as Equivariant SAC, and its
    free networks already enter the mixtures at that weight."""
    batch, rep = _batch(), SYM.skill_space.representation
    exact = agent_symmetry_errors(agent(arena("arena-gisd")), SYM, rep, batch)
    assert max(exact.values()) < 1e-5, exact
    partial = agent_symmetry_errors(agent(arena("arena-gisd", policy="partial")), SYM, rep, batch)
    assert max(partial.values()) < 1e-3, partial
    assert partial["phi"] < 1e-5 and max(partial["log_prob"], partial["critic"]) > 1e-7


def test_input_representations_follow_the_concatenation_order():
    """ρ_in of the critic is obs ⊕ skill ⊕ action in the order `SkillCritic.inputs` concatenates them."""
    rot, trivial = SYM.obs_rep, SYM.group.irreps()[0]
    rep = input_representation(CRITIC_INPUTS, obs=rot, skill=trivial * 3, action=rot * 2)
    expected = {
        ("obs", "skill", "action"): direct_sum([rot, trivial * 3, rot * 2]),
    }[CRITIC_INPUTS]
    g = SYM.group.elements[1]
    assert (rep(g) == expected(g)).all()
    assert ACTOR_INPUTS == CRITIC_INPUTS[:2]


def test_metra_runs_without_a_symmetry_and_gisd_does_not():
    build_agent(arena("arena-metra"), (2,), 2, None, torch.device("cpu"))
    with pytest.raises(UserError, match="declares a symmetry"):
        build_agent(arena("arena-gisd", policy="plain"), (2,), 2, None, torch.device("cpu"))


def test_labels():
    assert Metra().label(arena("arena-metra")) == "metra"
    assert Gisd().label(arena("arena-gisd"), "rot1") == "gisd-equivariant"
    assert Gisd(policy=Partial()).label(arena("arena-gisd", irreps="trivial,rot1"), "rot1") == (
        "gisd-partial[trivial,rot1]"
    )


def _batch(n: int = 16) -> dict:
    g = torch.Generator().manual_seed(1)
    return {
        "obs": torch.randn(n, 2, generator=g) * 3,
        "next_obs": torch.randn(n, 2, generator=g) * 3,
        "skill": torch.randn(n, 2, generator=g),
        "action": torch.rand(n, 2, generator=g) * 2 - 1,
    }
