"""The networks are exactly equivariant, the invariant heads invariant, and the checker flags broken symmetry."""

import copy

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn

from gisd.envs.ant import ant_d4_symmetry
from gisd.groups import (
    CyclicGroup,
    DihedralGroup,
    Representation,
    direct_sum,
    signed_permutation_representation,
)
from gisd.nn import (
    EquivariantGaussianPolicy,
    EquivariantLinear,
    EquivariantMLP,
    FlipEquivariantCNN,
    FlipEquivariantConv2d,
    GroupPooling,
    InvariantMLP,
    PixelEncoder,
    act,
    equivariance_error,
    image_flip,
    tanh_gaussian_log_prob,
    tanh_gaussian_sample,
)
from gisd.nn.members import member_linear
from gisd.nn.policy import LOG_STD_BOUNDS

torch.set_num_threads(1)

TOL = 1e-5  # float32, every group element
BROKEN = 1e-2  # what a broken symmetry gives, at the least
C4, C8, D1, D4 = CyclicGroup(4), CyclicGroup(8), DihedralGroup(1), DihedralGroup(4)
GROUPS = [C4, C8, D1, D4]


def ant_reps():
    """Ant's C4 action on its 29-d observation and on its 8 actuators."""
    s = [1, -1, -1, 1]
    perm, signs = list(range(29)), [1] * 29
    for i in (0, 4, 15, 18):  # planar pairs: x → y, y → -x
        perm[i], perm[i + 1], signs[i + 1] = i + 1, i, -1
    for start in (7, 21):  # hip_k, ankle_k at start + 2(k-1), for joints and joint velocities
        for k in range(4):
            perm[start + 2 * k], perm[start + 2 * k + 1] = start + 2 * ((k + 1) % 4), start + 2 * ((k + 1) % 4) + 1
            signs[start + 2 * k + 1] = s[k] * s[(k + 1) % 4]
    obs = signed_permutation_representation(C4, [(perm, signs)], name="ant_obs")
    # actuators: hip4, ankle4, hip1, ankle1, hip2, ankle2, hip3, ankle3; leg k sits at 2·(k mod 4)
    a_perm, a_signs = [0] * 8, [1] * 8
    for k in range(1, 5):
        here, there = 2 * (k % 4), 2 * ((k + 1) % 4)
        a_perm[here], a_perm[here + 1] = there, there + 1
        a_signs[here + 1] = s[k - 1] * s[k % 4]
    return obs, signed_permutation_representation(C4, [(a_perm, a_signs)], name="ant_action")


ANT_OBS, ANT_ACTION = ant_reps()
_ANT_D4 = ant_d4_symmetry()
ANT_D4_OBS, ANT_D4_ACTION = _ANT_D4.obs_rep, _ANT_D4.action_rep  # D4: the quarter turn and the mirror y → -y


def scrambled(rep: Representation, seed: int) -> Representation:
    """P ρ Pᵀ for a random signed permutation P: a signed-permutation rep with no block layout."""
    rng = np.random.default_rng(seed)
    P = np.zeros((rep.size, rep.size))
    P[rng.permutation(rep.size), np.arange(rep.size)] = rng.choice([-1.0, 1.0], rep.size)
    return Representation(rep.group, P @ rep.matrices @ P.T, name=f"scrambled({rep.name})")


@st.composite
def representations(draw, group):
    """A direct sum of 1-3 pieces (irreps, the regular rep), possibly scrambled by a signed permutation."""
    pieces = list(group.irreps()) + [group.regular_representation()]
    rep = direct_sum(draw(st.lists(st.sampled_from(pieces), min_size=1, max_size=3)))
    if rep.is_signed_permutation and draw(st.booleans()):
        rep = scrambled(rep, draw(st.integers(0, 2**16)))
    return rep


def randomize_(module: nn.Module, seed: int = 0) -> nn.Module:
    """Replace every parameter by fresh Gaussian values at its init scale: equivariance must not rely on the init."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in module.parameters():
            if p.numel():
                rms = float(p.pow(2).mean().sqrt()) or 0.1
                p.copy_(torch.randn(p.shape, generator=gen) * rms * 1.5)
    return module


def commutant_error(layer: EquivariantLinear) -> float:
    """max_g |ρ_out(g) W - W ρ_in(g)| and |ρ_out(g) b - b|, in float64."""
    with torch.no_grad():
        W, b = layer.weights()  # (members, out, in): the first member
    W, b = W[0].double().numpy(), None if b is None else b[0].double().numpy()
    err = 0.0
    for g in layer.rep_in.group:
        err = max(err, np.abs(layer.rep_out(g) @ W - W @ layer.rep_in(g)).max())
        if b is not None:
            err = max(err, np.abs(layer.rep_out(g) @ b - b).max())
    return err


# ---------------------------------------------------------------- EquivariantLinear
@settings(max_examples=25, deadline=None)
@given(data=st.data(), group=st.sampled_from(GROUPS), seed=st.integers(0, 1000))
def test_linear_is_equivariant_for_any_parameters(data, group, seed):
    rep_in, rep_out = data.draw(representations(group)), data.draw(representations(group))
    layer = randomize_(EquivariantLinear(rep_in, rep_out), seed)
    assert commutant_error(layer) < TOL
    assert equivariance_error(layer, rep_in, rep_out) < TOL


@settings(max_examples=25, deadline=None)
@given(data=st.data(), group=st.sampled_from(GROUPS))
def test_linear_spans_the_whole_commutant(data, group):
    """dim Hom_G(ρ_in, ρ_out) = (1/|G|) Σ_g tr ρ_in(g) tr ρ_out(g); the bias spans the fixed vectors of ρ_out."""
    rep_in, rep_out = data.draw(representations(group)), data.draw(representations(group))
    layer = EquivariantLinear(rep_in, rep_out)
    tr_in, tr_out = np.trace(rep_in.matrices, axis1=1, axis2=2), np.trace(rep_out.matrices, axis1=1, axis2=2)
    assert layer.n_params == round(float(tr_in @ tr_out) / group.order)
    assert (0 if layer.beta is None else layer.beta.numel()) == round(float(tr_out.sum()) / group.order)


def test_linear_on_ant_and_the_45_degree_irrep():
    """Signed permutations (Ant) use the orbit basis; C8's 45° rotation irrep needs the irrep basis."""
    rot45 = C8.irrep(1)
    assert not rot45.is_signed_permutation
    cases = [
        (ANT_OBS, C4.regular_representation() * 8),
        (C4.regular_representation() * 4, ANT_ACTION),
        (ANT_D4_OBS, D4.regular_representation() * 4),
        (D4.regular_representation() * 2, ANT_D4_ACTION),
        (rot45 * 2 + C8.irrep(3), C8.regular_representation() * 2),
        (C8.regular_representation() * 2, rot45),
    ]
    for rep_in, rep_out in cases:
        layer = randomize_(EquivariantLinear(rep_in, rep_out), seed=3)
        assert layer.signed_permutation == (rep_in.is_signed_permutation and rep_out.is_signed_permutation)
        assert commutant_error(layer) < TOL
        assert equivariance_error(layer, rep_in, rep_out) < TOL


def test_parameter_gradient_is_exact():
    """The gather-and-sum backward over each parameter's entries agrees with finite differences, both for a
    fresh assembly and for the cached one reattached to θ (what training uses)."""
    cases = [
        (ANT_OBS, C4.regular_representation() * 2),
        (C4.regular_representation() * 2, C4.regular_representation()),
        (ANT_D4_OBS, D4.regular_representation()),
        (D4.regular_representation(), direct_sum(list(D4.irreps()))),
        (C8.regular_representation(), C8.irrep(1)),
    ]
    for rep_in, rep_out in cases:
        layer = randomize_(EquivariantLinear(rep_in, rep_out)).double()
        x = torch.randn(3, rep_in.size, dtype=torch.float64)

        names = [n for n, _ in layer.named_parameters()]

        def fresh(*params):
            return torch.func.functional_call(_Assemble(layer), {f"layer.{n}": p for n, p in zip(names, params)}, (x,))

        def cached(*params):
            layer.clear_cache()  # gradcheck perturbs the parameters through .data, which the cache cannot see
            return torch.func.functional_call(layer, dict(zip(names, params)), (x,))

        params = tuple(p.detach().clone().requires_grad_() for p in layer.parameters())
        assert torch.autograd.gradcheck(fresh, params)
        assert torch.autograd.gradcheck(cached, params)


class _Assemble(torch.nn.Module):
    """A layer's forward through its differentiable `assemble()` (no cache)."""

    def __init__(self, layer):
        super().__init__()
        self.layer = layer

    def forward(self, x):
        return member_linear(x, *self.layer.assemble())


@pytest.mark.parametrize("rep_in", [ANT_OBS, ANT_D4_OBS], ids=lambda r: r.group.name)
def test_checker_flags_a_weight_off_the_commutant(rep_in):
    rep_out = rep_in.group.regular_representation() * 8
    layer = randomize_(EquivariantLinear(rep_in, rep_out))
    W, b = (t.detach() for t in layer.assemble())
    noise = 0.1 * torch.randn_like(W)
    layer.assemble = lambda: (W + noise, b)  # what a bug in the basis would produce
    layer.clear_cache()
    assert commutant_error(layer) > BROKEN
    assert equivariance_error(layer, rep_in, rep_out) > BROKEN


def test_init_matches_nn_linear_output_scale():
    torch.manual_seed(0)
    x = torch.randn(4096, 1024)
    ref = nn.Linear(1024, 1024)(x).std()
    for rep_in, rep_out in [
        (C4.regular_representation() * 256, C4.regular_representation() * 256),
        (C8.regular_representation() * 128, C8.irrep(1) * 16),
    ]:
        with torch.no_grad():
            y = EquivariantLinear(rep_in, rep_out)(x)
        assert 0.7 < float(y.detach().std() / ref) < 1.4, (rep_in.name, rep_out.name)


def test_size_mismatch_names_both_sizes_and_the_rep():
    layer = EquivariantLinear(ANT_OBS, ANT_ACTION)
    with pytest.raises(ValueError, match=r"size 29 \(rep_in ant_obs\).*size 28"):
        layer(torch.zeros(3, 28))
    with pytest.raises(ValueError, match="C4.*D4"):
        EquivariantLinear(ANT_OBS, D4.regular_representation())


# ---------------------------------------------------------------- the cache
@pytest.mark.parametrize("fused", [False, True])  # the fused kernel writes the weights without bumping versions
def test_cache_follows_optimizer_steps_and_no_grad_updates(fused):
    net = EquivariantMLP(ANT_OBS, ANT_ACTION, hidden=(64, 64))
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, fused=fused)  # a plain optimiser: no hook of its own
    x = torch.randn(32, 29)

    def cached_matches_fresh():
        net.eval()
        with torch.no_grad():
            out = net(x)
            h = x
            for m in net.layers:
                h = member_linear(h, *m.assemble()) if isinstance(m, EquivariantLinear) else m(h)
        net.train()
        return torch.equal(out, h)

    assert cached_matches_fresh()
    with torch.no_grad():
        before = net(x)
    for _ in range(3):
        opt.zero_grad()
        net(x).pow(2).sum().backward()
        opt.step()
        assert cached_matches_fresh()
    with torch.no_grad():
        assert not torch.allclose(net(x), before)
    assert equivariance_error(net, ANT_OBS, ANT_ACTION) < TOL

    target = copy.deepcopy(net)  # a Polyak target network updated in place, as SAC does
    with torch.no_grad():
        target(x)
        for t, p in zip(target.parameters(), net.parameters()):
            t.lerp_(p + 1.0, 0.5)
    net, kept = target, net
    assert cached_matches_fresh()
    net.load_state_dict(kept.state_dict())
    assert cached_matches_fresh()


def test_writes_through_data_need_clear_cache():
    """`.data` bypasses version counters: the cache goes stale until clear_cache() (the documented caveat)."""
    layer = EquivariantLinear(C4.regular_representation() * 2, C4.regular_representation() * 2)
    x = torch.randn(4, 8)
    with torch.no_grad():
        layer(x)
        layer.theta.data.add_(1.0)
        stale = layer(x)
        layer.clear_cache()
        fresh = layer(x)
    assert not torch.allclose(stale, fresh)
    assert torch.allclose(fresh, member_linear(x, *layer.assemble()))


# ---------------------------------------------------------------- MLPs and pooling
def group_reps(group):
    """An input with every irrep and a regular copy, and an output with every irrep."""
    irreps = list(group.irreps())
    return direct_sum(irreps + [group.regular_representation()]), direct_sum(irreps)


@pytest.mark.parametrize("group", GROUPS, ids=lambda G: G.name)
def test_mlp_is_equivariant_and_critic_invariant(group):
    rep_in, rep_out = group_reps(group)
    hidden = (4 * group.order, 4 * group.order)
    mlp = randomize_(EquivariantMLP(rep_in, rep_out, hidden=hidden), seed=1)
    assert equivariance_error(mlp, rep_in, rep_out) < TOL
    critic = randomize_(InvariantMLP(rep_in, 2, hidden=hidden), seed=2)
    assert equivariance_error(critic, rep_in, None) < TOL
    linear_critic = randomize_(InvariantMLP(rep_in, 3, hidden=()), seed=3)
    assert equivariance_error(linear_critic, rep_in, None) < TOL


def test_ant_networks_at_full_width():
    actor = randomize_(EquivariantMLP(ANT_OBS, ANT_ACTION, hidden=(1024, 1024)), seed=4)
    assert equivariance_error(actor, ANT_OBS, ANT_ACTION) < TOL
    critic = randomize_(InvariantMLP(ANT_OBS + ANT_ACTION, 1, hidden=(1024, 1024)), seed=5)
    assert equivariance_error(critic, ANT_OBS + ANT_ACTION, None) < TOL


def test_checker_flags_a_pointwise_activation_on_sign_flipping_features():
    """Why hidden reps must be permutations: ReLU does not commute with a sign flip."""
    signed_hidden = ANT_ACTION * 4
    with pytest.raises(ValueError, match="not a permutation representation"):
        EquivariantMLP(ANT_OBS, ANT_ACTION, hidden=(signed_hidden,))
    broken = nn.Sequential(
        EquivariantLinear(ANT_OBS, signed_hidden), nn.ReLU(), EquivariantLinear(signed_hidden, ANT_ACTION)
    )
    assert equivariance_error(randomize_(broken), ANT_OBS, ANT_ACTION) > BROKEN


def test_checker_flags_pooling_that_is_not_a_group_mean():
    critic = randomize_(InvariantMLP(ANT_OBS, 1, hidden=(64,)))
    pool = critic.layers[2]
    assert isinstance(pool, GroupPooling)
    critic.layers[2] = type(
        "FirstElement", (nn.Module,), {"forward": lambda self, x: x.unflatten(-1, (pool.fields, 4))[..., 0]}
    )()
    assert equivariance_error(critic, ANT_OBS, None) > BROKEN


def test_bad_widths_and_pooling_inputs_raise():
    with pytest.raises(ValueError, match=r"hidden width 30 .* \|G\| = 4"):
        EquivariantMLP(ANT_OBS, ANT_ACTION, hidden=(64, 30))
    with pytest.raises(ValueError, match="regular representation of C4"):
        GroupPooling(ANT_OBS)
    with pytest.raises(ValueError, match="GroupPooling expects inputs of size 8"):
        GroupPooling(C4.regular_representation() * 2)(torch.zeros(2, 4))


# ---------------------------------------------------------------- the policy head
def log_prob_invariance_error(policy, rep_in, action_rep, seed=0):
    """max over g of |log π(g·a | g·s) - log π(a | s)| for sampled a."""
    torch.manual_seed(seed)
    s = torch.randn(64, rep_in.size)
    with torch.no_grad():
        a, logp = policy.sample(s)
        a = a.clamp(-0.999, 0.999)
        logp = tanh_gaussian_log_prob(*policy(s), a)
        return max(
            float((tanh_gaussian_log_prob(*policy(act(rep_in, g, s)), act(action_rep, g, a)) - logp).abs().max())
            for g in rep_in.group
        )


@pytest.mark.parametrize("group", [C4, D4], ids=lambda G: G.name)
def test_policy_mean_and_log_std_transform_and_log_prob_is_invariant(group):
    cases = [(ANT_OBS, ANT_ACTION) if group == C4 else (ANT_D4_OBS, ANT_D4_ACTION)]
    cases.append(group_reps(group))
    for rep_in, action_rep in cases:
        policy = randomize_(EquivariantGaussianPolicy(rep_in, action_rep, hidden=(8 * group.order,)), seed=6)
        assert equivariance_error(policy, rep_in, (action_rep, action_rep.abs())) < TOL
        assert log_prob_invariance_error(policy, rep_in, action_rep) < 1e-4
        log_std = policy(torch.randn(256, rep_in.size) * 50)[1]
        assert float(log_std.min()) >= LOG_STD_BOUNDS[0] and float(log_std.max()) <= LOG_STD_BOUNDS[1]


@pytest.mark.parametrize("obs, action", [(ANT_OBS, ANT_ACTION), (ANT_D4_OBS, ANT_D4_ACTION)], ids=["C4", "D4"])
def test_checker_flags_a_log_std_that_flips_sign_with_the_action(obs, action):
    policy = randomize_(EquivariantGaussianPolicy(obs, action, hidden=(64,)), seed=7)
    policy.log_std_head = randomize_(
        EquivariantLinear(policy.mean_head.rep_in, action), seed=7
    )  # log σ moved by ρ_A, not |ρ_A|
    assert equivariance_error(policy, obs, (action, action.abs())) > BROKEN
    assert log_prob_invariance_error(policy, obs, action) > BROKEN


def test_tanh_gaussian_log_prob_matches_the_change_of_variables():
    torch.manual_seed(0)
    # moderate values, so that u = atanh(a) is recoverable from float32 actions for the reference
    mean, log_std = 0.5 * torch.randn(128, 8), torch.empty(128, 8).uniform_(-2, -0.5)
    a, logp = tanh_gaussian_sample(mean, log_std)
    u = torch.atanh(a.double())
    normal = torch.distributions.Normal(mean.double(), log_std.double().exp())
    expected = (normal.log_prob(u) - torch.log1p(-(torch.tanh(u) ** 2))).sum(-1)
    assert torch.allclose(logp.double(), expected, atol=1e-3)
    assert torch.allclose(tanh_gaussian_log_prob(mean, log_std, a), logp, atol=1e-3)
    assert torch.equal(tanh_gaussian_sample(mean, log_std, deterministic=True)[0], torch.tanh(mean))


def test_policy_rejects_a_rotation_that_is_not_a_signed_permutation():
    with pytest.raises(ValueError, match="signed permutations.*shared std"):
        EquivariantGaussianPolicy(C8.regular_representation(), C8.irrep(1), hidden=(16,))


# ---------------------------------------------------------------- pixel encoders
def frames(n=2, seed=0):
    return torch.randint(0, 256, (n, 9, 64, 64), generator=torch.Generator().manual_seed(seed), dtype=torch.uint8)


def test_flip_cnn_is_equivariant_on_64x64_frame_stacks():
    cnn = randomize_(FlipEquivariantCNN(), seed=8)
    assert cnn.out_dim == PixelEncoder().out_dim == 1536
    assert cnn.out_rep.is_permutation and cnn.out_rep.size == cnn.out_dim
    x = frames()
    assert equivariance_error(cnn, image_flip, cnn.out_rep, x, elements=D1.elements, relative=True) < TOL
    assert cnn(x.reshape(2, -1)).shape == (2, 1536)  # flat frame stacks too
    padded = randomize_(FlipEquivariantCNN(padding=1, crop=0, channels=(8, 8, 8, 8)), seed=9)
    assert padded.out_size == 4
    assert equivariance_error(padded, image_flip, padded.out_rep, x, elements=D1.elements, relative=True) < TOL
    critic = nn.Sequential(cnn, randomize_(InvariantMLP(cnn.out_rep, 1, hidden=(32,))))
    assert equivariance_error(critic, image_flip, None, x, elements=D1.elements, relative=True) < TOL


def test_checker_flags_a_flip_cnn_at_a_size_that_breaks_it():
    """Kernel 4, stride 2 on an odd width: the windows are not mirror-symmetric (64 → 31 at layer 2)."""
    with pytest.raises(ValueError, match="layer 2 sees width 31"):
        FlipEquivariantCNN(crop=0)
    conv = randomize_(FlipEquivariantConv2d(4, 4, kernel_size=4, stride=2, padding=0))
    x = torch.randn(2, 8, 31, 31)
    fields = lambda g, y: image_flip(g, y.unflatten(1, (-1, 2)).flip(2).flatten(1, 2)) if g.flip else y  # noqa: E731
    assert equivariance_error(conv, fields, fields, torch.randn(2, 8, 30, 30), elements=D1.elements) < TOL
    assert equivariance_error(conv, fields, fields, x, elements=D1.elements) > BROKEN
    plain = PixelEncoder()
    assert (
        equivariance_error(
            plain, image_flip, FlipEquivariantCNN().out_rep, frames(), elements=D1.elements, relative=True
        )
        > BROKEN
    )
