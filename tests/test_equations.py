"""METRA's and SAC's equations, value by value.

Every loss of `gisd.agents.losses` against numbers worked out by hand from its equation (REFERENCE §1), the
direction each loss moves its variable, the target critics' Polyak step after a whole update, the
orbit-averaged observation statistics (by hand on a small signed-permutation representation and on the
Ant's C4 action) and GISD's coverage region [-30, 30)².
"""

import math

import numpy as np
import pytest
import torch

from gisd.agents import losses
from gisd.agents.methods import build_agent
from gisd.agents.networks import Normalizer, orbit_averaged_statistics
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs.ant import ant_symmetry
from gisd.envs.statistics import observation_statistics
from gisd.evaluation import coverage
from gisd.groups import CyclicGroup, FourierSpace, Representation
from gisd.training.config import Config, preset

torch.set_num_threads(1)


def leaf(values):
    return torch.tensor(values, dtype=torch.float32, requires_grad=True)


def close(actual, expected, **tol):
    torch.testing.assert_close(actual.detach(), torch.as_tensor(expected, dtype=actual.dtype), **tol)


# ------------------------------------------------------------------ the skill reward and the constraint
def test_skill_reward_is_the_latent_step_projected_on_the_skill():
    """r(s, z, s′) = (φ(s′) − φ(s))ᵀ z, one value per transition."""
    phi_s = torch.tensor([[1.0, 2.0], [0.0, -1.0], [0.5, 0.5]])
    phi_next = torch.tensor([[2.0, 4.0], [3.0, 1.0], [0.5, 0.5]])
    z = torch.tensor([[0.6, 0.8], [-1.0, 0.0], [0.0, 1.0]])
    r = losses.skill_reward(phi_s, phi_next, z)
    close(r, [(2.0 - 1.0) * 0.6 + (4.0 - 2.0) * 0.8, (3.0 - 0.0) * -1.0 + (1.0 + 1.0) * 0.0, 0.0])


def test_skill_reward_changes_sign_with_the_direction_of_travel():
    """Moving along z earns reward, moving against it costs the same amount."""
    phi = torch.tensor([[0.0, 0.0]])
    step = torch.tensor([[0.3, -0.4]])
    z = torch.tensor([[0.6, -0.8]])
    forward = losses.skill_reward(phi, phi + step, z)
    backward = losses.skill_reward(phi + step, phi, z)
    close(forward, [0.3 * 0.6 + 0.4 * 0.8])
    close(backward, [-(0.3 * 0.6 + 0.4 * 0.8)])


# latent steps Δφ of three transitions, and ‖Δφ‖² as a mean over the two dims and as a sum
DELTAS = [[0.1, 0.2], [1.0, 2.0], [1.2, 0.6]]
SQ_MEAN = [(0.1**2 + 0.2**2) / 2, (1.0 + 4.0) / 2, (1.2**2 + 0.6**2) / 2]  # 0.025, 2.5, 0.9
SQ_SUM = [0.1**2 + 0.2**2, 1.0 + 4.0, 1.2**2 + 0.6**2]  # 0.05, 5.0, 1.8


def constraint_inputs():
    phi_s = torch.tensor([[0.0, 0.0], [1.0, 1.0], [-1.0, 0.5]])
    phi_next = (phi_s + torch.tensor(DELTAS)).requires_grad_(True)
    return phi_s, phi_next


@pytest.mark.parametrize("reduce, sq", [("mean", SQ_MEAN), ("sum", SQ_SUM)])
def test_constraint_penalty_is_one_minus_the_squared_step_capped_at_the_slack(reduce, sq):
    """penalty = min(ε, 1 − ‖Δφ‖²), ‖Δφ‖² a mean over latent dims (METRA's code) or a sum (the papers)."""
    slack = 0.25
    phi_s, phi_next = constraint_inputs()
    penalty = losses.constraint_penalty(phi_s, phi_next, slack, reduce)
    close(penalty, [min(slack, 1.0 - d) for d in sq])


def test_constraint_penalty_values_mean_and_sum_differ_by_the_dimension():
    """The mean-reduced constraint ‖Δφ‖²/D ≤ 1 and the summed one ‖Δφ‖² ≤ 1 give different penalties."""
    phi_s, phi_next = constraint_inputs()
    close(losses.constraint_penalty(phi_s, phi_next, 0.25, "mean"), [0.25, 1.0 - 2.5, 1.0 - 0.9])
    close(losses.constraint_penalty(phi_s, phi_next, 0.25, "sum"), [0.25, 1.0 - 5.0, 1.0 - 1.8])


def test_constraint_penalty_at_the_default_slack():
    """With METRA's ε = 1e-3 a transition well inside the constraint contributes exactly ε."""
    phi_s, phi_next = constraint_inputs()
    close(losses.constraint_penalty(phi_s, phi_next, 1e-3, "mean"), [1e-3, 1.0 - 2.5, 1e-3], rtol=1e-6, atol=1e-8)


def test_constraint_penalty_passes_no_gradient_where_it_is_capped():
    """d penalty / d φ(s′) = −2 Δφ / D where 1 − ‖Δφ‖² < ε, and 0 where the cap ε holds."""
    phi_s, phi_next = constraint_inputs()
    losses.constraint_penalty(phi_s, phi_next, 0.25, "mean").sum().backward()
    close(phi_next.grad, [[0.0, 0.0], [-2 * 1.0 / 2, -2 * 2.0 / 2], [-2 * 1.2 / 2, -2 * 0.6 / 2]])


# ------------------------------------------------------------------ φ and the dual variable
def test_phi_loss_is_minus_the_mean_of_reward_plus_lambda_times_penalty():
    """L_φ = −E[r + λ·penalty], with λ a constant for φ."""
    reward, penalty = leaf([1.0, 2.0, 3.0]), leaf([1e-3, -0.5, -2.0])
    log_lam = torch.nn.Parameter(torch.tensor(math.log(30.0)))
    loss = losses.phi_loss(reward, penalty, log_lam.exp())
    lam = 30.0
    close(loss, -((1.0 + lam * 1e-3) + (2.0 - lam * 0.5) + (3.0 - lam * 2.0)) / 3, rtol=1e-6, atol=1e-5)
    loss.backward()
    close(reward.grad, [-1 / 3] * 3)  # a larger reward lowers the loss: φ climbs the reward
    close(penalty.grad, [-lam / 3] * 3, rtol=1e-5, atol=1e-6)
    assert log_lam.grad is None


def test_dual_loss_is_log_lambda_times_the_mean_penalty():
    """L_λ = log λ · E[penalty]: its gradient in log λ is the mean penalty, and no gradient reaches φ."""
    penalty = leaf([1e-3, -0.5, -2.0])
    log_lam = torch.nn.Parameter(torch.tensor(math.log(30.0)))
    loss = losses.dual_loss(log_lam, penalty)
    mean_penalty = (1e-3 - 0.5 - 2.0) / 3
    close(loss, math.log(30.0) * mean_penalty, rtol=1e-6, atol=1e-6)
    loss.backward()
    close(log_lam.grad, mean_penalty, rtol=1e-6, atol=1e-7)
    assert penalty.grad is None


@pytest.mark.parametrize("penalty, rises", [(-0.5, True), (1e-3, False)])
def test_a_descent_step_on_the_dual_loss_raises_lambda_only_while_the_constraint_is_violated(penalty, rises):
    """λ grows while ‖Δφ‖² exceeds its bound (penalty < 0) and shrinks while it holds (penalty = ε > 0)."""
    log_lam = torch.nn.Parameter(torch.tensor(math.log(30.0)))
    losses.dual_loss(log_lam, torch.full((4,), penalty)).backward()
    stepped = float(log_lam.detach() - 0.1 * log_lam.grad)
    assert (stepped > math.log(30.0)) == rises


# ------------------------------------------------------------------ SAC
def test_bellman_target_bootstraps_the_soft_value_of_the_next_state():
    """y = r + γ (min Q̄(s′, a′) − α log π(a′ | s′)), α held fixed."""
    alpha = torch.nn.Parameter(torch.tensor(0.2))
    next_q = leaf([3.0, -1.0])
    y = losses.bellman_target(torch.tensor([1.0, 2.0]), next_q, torch.tensor([0.5, -2.0]), alpha, 0.9)
    close(y, [1.0 + 0.9 * (3.0 - 0.2 * 0.5), 2.0 + 0.9 * (-1.0 - 0.2 * -2.0)])
    y.sum().backward()
    close(next_q.grad, [0.9, 0.9])
    assert alpha.grad is None


def test_bellman_target_drops_the_bootstrap_on_terminal_steps():
    """y = r + γ (1 − done)(min Q̄ − α log π): done = 1 leaves r, done = 0 and no flag bootstrap alike."""
    args = (
        torch.tensor([1.0, 2.0, -0.5]),
        torch.tensor([3.0, -1.0, 4.0]),
        torch.tensor([0.5, -2.0, 1.0]),
        torch.tensor(0.2),
        0.9,
    )
    bootstrap = [1.0 + 0.9 * (3.0 - 0.2 * 0.5), 2.0 + 0.9 * (-1.0 - 0.2 * -2.0), -0.5 + 0.9 * (4.0 - 0.2 * 1.0)]
    close(losses.bellman_target(*args, done=torch.tensor([0.0, 1.0, 0.0])), [bootstrap[0], 2.0, bootstrap[2]])
    close(losses.bellman_target(*args, done=torch.ones(3)), [1.0, 2.0, -0.5])
    close(losses.bellman_target(*args, done=torch.zeros(3)), bootstrap)
    assert torch.equal(losses.bellman_target(*args), losses.bellman_target(*args, done=torch.zeros(3)))
    assert torch.equal(losses.bellman_target(*args, done=None), losses.bellman_target(*args))


def test_actor_loss_is_alpha_log_pi_minus_q():
    """L_π = E[α log π(a | s) − min Q(s, a)], α held fixed."""
    q, log_prob = leaf([1.0, 4.0]), leaf([-1.0, 3.0])
    log_alpha = torch.nn.Parameter(torch.tensor(math.log(0.5)))
    loss = losses.actor_loss(q, log_prob, log_alpha.exp())
    close(loss, ((0.5 * -1.0 - 1.0) + (0.5 * 3.0 - 4.0)) / 2)
    loss.backward()
    close(q.grad, [-0.5, -0.5])
    close(log_prob.grad, [0.25, 0.25])
    assert log_alpha.grad is None


def test_actor_loss_decreases_as_q_rises():
    """The policy is pushed toward actions of higher value and toward lower log-probability (more entropy)."""
    alpha = torch.tensor(0.1)
    base = losses.actor_loss(torch.tensor([1.0]), torch.tensor([0.0]), alpha)
    assert losses.actor_loss(torch.tensor([2.0]), torch.tensor([0.0]), alpha) < base
    assert losses.actor_loss(torch.tensor([1.0]), torch.tensor([-1.0]), alpha) < base


def test_alpha_loss_is_minus_log_alpha_times_log_pi_plus_target_entropy():
    """L_α = −E[log α · (log π + H̄)], the log-probabilities held fixed."""
    log_alpha = torch.nn.Parameter(torch.tensor(0.3))
    log_prob = leaf([1.0, 3.0])
    loss = losses.alpha_loss(log_alpha, log_prob, target_entropy=-4.0)
    close(loss, -0.3 * ((1.0 - 4.0) + (3.0 - 4.0)) / 2)
    loss.backward()
    close(log_alpha.grad, -((1.0 - 4.0) + (3.0 - 4.0)) / 2)
    assert log_prob.grad is None


@pytest.mark.parametrize("log_prob, grows", [(5.0, True), (2.0, False)])
def test_alpha_grows_while_the_entropy_is_below_its_target_and_shrinks_above_it(log_prob, grows):
    """With H̄ = −4: log π = 5 (entropy −5 < H̄) raises α; log π = 2 (entropy −2 > H̄) lowers it."""
    log_alpha = torch.nn.Parameter(torch.tensor(math.log(0.01)))
    losses.alpha_loss(log_alpha, torch.full((8,), log_prob), target_entropy=-4.0).backward()
    assert (float(log_alpha.grad) < 0) == grows


def test_polyak_update_moves_each_target_parameter_a_fraction_tau_toward_the_source():
    """θ̄ ← (1 − τ) θ̄ + τ θ, parameter by parameter."""
    target, source = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    with torch.no_grad():
        target.weight.copy_(torch.tensor([[1.0, 2.0], [3.0, 4.0]]))
        target.bias.copy_(torch.tensor([0.0, -1.0]))
        source.weight.copy_(torch.tensor([[5.0, 2.0], [-1.0, 0.0]]))
        source.bias.copy_(torch.tensor([4.0, 1.0]))
    losses.polyak_update(target, source, 0.25)
    close(target.weight, [[0.75 * 1.0 + 0.25 * 5.0, 2.0], [0.75 * 3.0 - 0.25, 0.75 * 4.0]])
    close(target.bias, [0.25 * 4.0, -0.75 + 0.25])
    close(source.weight, [[5.0, 2.0], [-1.0, 0.0]])


# ------------------------------------------------------------------ the target critics in a whole update
def small_agent(name):
    torch.manual_seed(0)
    if name == "metra":
        cfg = preset("ant-metra").override(hidden=(32, 32))
        return build_agent(cfg, (29,), 8, None, torch.device("cpu"))
    cfg = preset("ant-gisd").override(policy=name, hidden=(32, 32), partial_free_hidden=(16,))
    return build_agent(cfg, (29,), 8, ant_symmetry(), torch.device("cpu"))


def random_batch(n, skill_dim, seed=0, center=None, scale=None):
    g = torch.Generator().manual_seed(seed)
    obs, nxt = torch.randn(n, 29, generator=g), torch.randn(n, 29, generator=g)
    if center is not None:
        c, s = torch.as_tensor(center, dtype=torch.float32), torch.as_tensor(scale, dtype=torch.float32)
        obs, nxt = c + s * obs, c + s * nxt
    return {
        "obs": obs,
        "next_obs": nxt,
        "action": torch.rand(n, 8, generator=g) * 2 - 1,
        "skill": torch.nn.functional.normalize(torch.randn(n, skill_dim, generator=g), dim=-1),
        "done": (torch.arange(n) % 5 == 4).float(),
    }


@pytest.mark.parametrize("name", ["metra", "equivariant", "partial"])
def test_one_update_moves_every_target_parameter_to_one_minus_tau_old_target_plus_tau_new_critic(name):
    """θ̄′ = (1 − τ) θ̄ + τ θ′ for both target critics, θ′ the critic after the same update's critic step."""
    agent = small_agent(name)
    # targets apart from the critics, so that a skipped or a wrong step is far from the expected one
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for p in agent.target.parameters():
            p.add_(0.1 * torch.randn(p.shape, generator=g))
    pairs = [(agent.target, agent.critic)]  # both twins: every parameter carries the member axis
    old = [[p.detach().clone() for p in target.parameters()] for target, _ in pairs]
    agent.update(random_batch(64, agent.skill_dim))
    tau = agent.tau
    for (target, critic), before in zip(pairs, old):
        names = [n for n, _ in target.named_parameters()]
        assert names == [n for n, _ in critic.named_parameters()] and len(names) == len(before) > 0
        for n, t, b, c in zip(names, target.parameters(), before, critic.parameters()):
            expected = (1 - tau) * b + tau * c.detach()
            torch.testing.assert_close(t.detach(), expected, rtol=1e-6, atol=1e-7, msg=lambda m: f"{n}: {m}")


@pytest.mark.parametrize("name", ["equivariant", "partial"])
def test_target_critics_compute_with_their_updated_parameters(name):
    """Q̄ after the Polyak step is the network of its new parameters (no stale assembled weights)."""
    import copy

    agent = small_agent(name)
    batch = random_batch(16, agent.skill_dim, seed=5)
    with torch.no_grad():
        agent.target(batch["obs"], batch["skill"], batch["action"])  # a cached assembly before the step
    agent.update(random_batch(64, agent.skill_dim))
    fresh = copy.deepcopy(agent.critic)
    fresh.load_state_dict(agent.target.state_dict())
    with torch.no_grad():
        torch.testing.assert_close(
            agent.target(batch["obs"], batch["skill"], batch["action"]),
            fresh(batch["obs"], batch["skill"], batch["action"]),
            rtol=1e-6,
            atol=1e-6,
        )


# ------------------------------------------------------------------ orbit-averaged statistics
def c4_on_r8() -> Representation:
    """C4 on R⁸ = regular (cycles coords 0→1→2→3→0) ⊕ 90° rotation of (4, 5) ⊕ trivial (6) ⊕ sign (7)."""
    m = np.zeros((8, 8))
    for j in range(4):
        m[(j + 1) % 4, j] = 1.0
    m[4:6, 4:6] = [[0.0, -1.0], [1.0, 0.0]]
    m[6, 6], m[7, 7] = 1.0, -1.0
    return Representation.from_generators(CyclicGroup(4), [m])


def test_orbit_averaged_statistics_by_hand_on_a_signed_permutation_representation():
    """mean ↦ (1/|G|) Σ_g ρ(g) mean (its invariant part); σ² ↦ the average of σ² over each orbit of coordinates."""
    mean = np.array([1.0, 2.0, 3.0, 6.0, 5.0, -1.0, 7.0, 4.0])
    std = np.array([1.0, 2.0, 3.0, 4.0, 1.0, 3.0, 2.0, 5.0])
    m, s = orbit_averaged_statistics(mean, std, c4_on_r8())
    regular_mean = (1.0 + 2.0 + 3.0 + 6.0) / 4
    np.testing.assert_allclose(m, [regular_mean] * 4 + [0.0, 0.0, 7.0, 0.0], atol=1e-12)
    regular_std = math.sqrt((1.0 + 4.0 + 9.0 + 16.0) / 4)  # √7.5, not the mean σ 2.5
    rotation_std = math.sqrt((1.0 + 9.0) / 2)  # √5, not the mean σ 2
    np.testing.assert_allclose(s, [regular_std] * 4 + [rotation_std] * 2 + [2.0, 5.0], rtol=1e-12)


def test_orbit_averaged_statistics_of_invariant_statistics_are_unchanged():
    """Statistics that the group already fixes are their own orbit average."""
    mean = np.array([2.0] * 4 + [0.0, 0.0, -3.0, 0.0])
    std = np.array([1.5] * 4 + [0.5, 0.5, 2.0, 4.0])
    m, s = orbit_averaged_statistics(mean, std, c4_on_r8())
    np.testing.assert_allclose(m, mean, atol=1e-12)
    np.testing.assert_allclose(s, std, rtol=1e-12)


# The Ant observation (REFERENCE §3): the (x, y) parts of the torso position, the quaternion, the linear and
# the angular velocity rotate by 90°; torso z, quaternion w and z and the vertical velocities are invariant;
# hips cycle, ankles cycle with the signs s = (+, −, −, +) of their axes, in qpos and in qvel.
ANT_ROTATED_PAIRS = [(0, 1), (4, 5), (15, 16), (18, 19)]
ANT_INVARIANT = [2, 3, 6, 17, 20]
ANT_HIPS = [[7, 9, 11, 13], [21, 23, 25, 27]]
ANT_ANKLES = [[8, 10, 12, 14], [22, 24, 26, 28]]
ANKLE_SIGNS = [1.0, -1.0, -1.0, 1.0]


def ant_orbit_statistics_by_hand(mean, std):
    m, var = np.zeros(29), np.zeros(29)
    for i, j in ANT_ROTATED_PAIRS:
        m[i] = m[j] = 0.0
        var[i] = var[j] = (std[i] ** 2 + std[j] ** 2) / 2
    for i in ANT_INVARIANT:
        m[i], var[i] = mean[i], std[i] ** 2
    for idx in ANT_HIPS:
        for i in idx:
            m[i] = sum(mean[j] for j in idx) / 4
            var[i] = sum(std[j] ** 2 for j in idx) / 4
    for idx in ANT_ANKLES:
        # s_k · ankle_k is what cycles
        common = sum(s * mean[j] for s, j in zip(ANKLE_SIGNS, idx)) / 4
        for s, i in zip(ANKLE_SIGNS, idx):
            m[i] = s * common
            var[i] = sum(std[j] ** 2 for j in idx) / 4
    return m, np.sqrt(var)


def test_ant_orbit_averaged_statistics_by_hand():
    """On the Ant's C4 action: rotated pairs lose their mean and share a variance, hips and ankles share theirs."""
    mean, std = observation_statistics("ant")
    assert sorted(sum(map(list, ANT_ROTATED_PAIRS), []) + ANT_INVARIANT + sum(ANT_HIPS + ANT_ANKLES, [])) == list(
        range(29)
    )
    m, s = orbit_averaged_statistics(mean, std, ant_symmetry().obs_rep)
    hm, hs = ant_orbit_statistics_by_hand(mean, std)
    np.testing.assert_allclose(m, hm, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(s, hs, rtol=1e-12)


def orbit_agent(normalize_obs="orbit"):
    torch.manual_seed(0)
    cfg = Config(
        env="ant",
        algo="gisd",
        policy="equivariant",
        normalize_obs=normalize_obs,
        hidden=(32, 32),
        partial_free_hidden=(16,),
    )
    return build_agent(cfg, (29,), 8, ant_symmetry(), torch.device("cpu"))


def test_gisd_agent_with_orbit_normalisation_normalises_every_network_by_the_orbit_averaged_statistics():
    """φ_F, the actor, both critics and both targets divide by the orbit-averaged Ant statistics."""
    agent = orbit_agent()
    hm, hs = ant_orbit_statistics_by_hand(*observation_statistics("ant"))
    for name in ("phi", "actor", "critic", "target"):
        norms = [m for m in getattr(agent, name).modules() if isinstance(m, Normalizer)]
        assert len(norms) == 1 and norms[0].active, name
        close(norms[0].mean, hm, rtol=1e-6, atol=1e-7, msg=name)
        close(norms[0].std, hs, rtol=1e-6, atol=1e-7, msg=name)


def test_gisd_agent_with_orbit_normalisation_is_exactly_symmetric():
    """With orbit-averaged statistics φ_F stays equivariant, the actor equivariant and the critics invariant
    to float32 rounding; METRA's raw statistics break all of them (the check can fail)."""
    mean, std = observation_statistics("ant")
    batch = random_batch(64, 2, seed=1, center=mean, scale=std)
    skill_rep = FourierSpace.from_spec(ant_symmetry().group, "rot1").representation
    errs = agent_symmetry_errors(orbit_agent(), ant_symmetry(), skill_rep, batch)
    assert max(errs.values()) < 1e-5, errs
    raw = agent_symmetry_errors(orbit_agent("preset"), ant_symmetry(), skill_rep, batch)
    assert min(raw.values()) > 1e-3, raw


# ------------------------------------------------------------------ coverage
REGION = (-30.0, 30.0, -30.0, 30.0)
ONE_CELL = 1 / 3600


@pytest.mark.parametrize(
    "point, frac",
    [
        ((30.0, 0.0), 0.0),
        ((0.0, 30.0), 0.0),
        ((30.0, 30.0), 0.0),
        ((-30.001, 0.0), 0.0),
        ((0.0, -30.001), 0.0),
        ((29.999, 0.0), ONE_CELL),
        ((0.0, 29.999), ONE_CELL),
        ((-30.0, 0.0), ONE_CELL),
        ((0.0, -30.0), ONE_CELL),
        ((-30.0, -30.0), ONE_CELL),
        ((29.999, 29.999), ONE_CELL),
    ],
)
def test_region_coverage_counts_the_half_open_cells_of_the_region(point, frac):
    """[-30, 30)² holds the 3,600 cells floor(x), floor(y) ∈ {-30, …, 29}: cell 30 is outside."""
    assert coverage.region_coverage(np.array([point]), REGION) == frac


def test_region_coverage_of_every_cell_plus_the_upper_edges_is_exactly_one():
    """Every cell centre of the region, and points on its upper edges that belong to no cell of it."""
    c = np.arange(-30, 30) + 0.5
    centres = np.stack(np.meshgrid(c, c), -1).reshape(-1, 2)
    edges = np.array([[30.0, y] for y in c] + [[x, 30.0] for x in c] + [[30.0, 30.0]])
    assert coverage.region_coverage(np.concatenate([centres, edges]), REGION) == 1.0
    assert coverage.region_coverage(edges, REGION) == 0.0
    assert coverage.region_coverage(centres[::2], REGION) == 1800 / 3600


def test_region_coverage_counts_each_cell_once_and_floors_negative_coordinates():
    """(-0.5, 0) and (0.5, 0) lie in the different cells -1 and 0; points in one cell count once."""
    xy = np.array([[-0.5, 0.0], [0.5, 0.0], [0.25, 0.75], [-29.5, -29.5], [-29.9, -29.1]])
    assert coverage.region_coverage(xy, REGION) == 3 / 3600
    assert coverage.coverage(xy) == 3


def test_region_coverage_with_larger_cells():
    """With 2×2 cells [-30, 30)² has 900 cells; x = 30 is still outside, x = 29.999 inside."""
    assert coverage.region_coverage(np.array([[30.0, 0.0]]), REGION, cell=2.0) == 0.0
    assert coverage.region_coverage(np.array([[29.999, 0.0], [-30.0, -30.0]]), REGION, cell=2.0) == 2 / 900


def test_a_region_off_the_cell_grid_counts_the_cells_it_overlaps_at_both_ends():
    """(-2.5, 2.5)² overlaps cells -3..2 on each axis: 36 cells, the same at the low and the high end."""
    region = (-2.5, 2.5, -2.5, 2.5)
    assert coverage.region_coverage(np.array([[2.2, 0.0]]), region) == pytest.approx(1 / 36)
    assert coverage.region_coverage(np.array([[-2.7, 0.0]]), region) == pytest.approx(1 / 36)
    assert coverage.region_coverage(np.array([[3.1, 0.0]]), region) == 0.0
