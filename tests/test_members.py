"""An ensemble of E networks is E networks: each member of a layer with members computes, bit for bit, what
the layer alone computes, forward and backward; each member is initialised as the layer alone would be;
and an equivariant layer's members are each equivariant."""

import pytest
import torch
from torch import nn

from gisd.agents.networks import mlp
from gisd.groups import CyclicGroup, regular_representation
from gisd.nn import EquivariantLinear, equivariance_error
from gisd.nn.members import MemberLinear, member_linear, members_of, stack_members

C4 = CyclicGroup(4)
REG = regular_representation(C4)


# Both paths of member_linear: member by member (a single output, few inputs, few outputs, few rows) and one
# batched product. On AVX2 CPUs the batched weight gradient differs with 4 to 11 outputs and with few inputs.
@pytest.mark.parametrize("inputs", [6, 39, 64, 128])
@pytest.mark.parametrize("out", [1, 2, 4, 8, 11, 16, 64, 128])
@pytest.mark.parametrize("rows", [8, 256])
def test_each_member_of_a_member_linear_is_bitwise_a_single_linear_forward_and_backward(inputs, out, rows):
    torch.manual_seed(0)
    singles = [nn.Linear(inputs, out) for _ in range(3)]
    layer = MemberLinear(inputs, out, members=3)
    with torch.no_grad():
        layer.weight.copy_(torch.stack([s.weight for s in singles]))
        layer.bias.copy_(torch.stack([s.bias for s in singles]))
    x = torch.randn(3, rows, inputs, requires_grad=True)
    y = layer(x)
    for e, s in enumerate(singles):
        assert torch.equal(y[e], s(x[e]))
    g = torch.randn_like(y)
    y.backward(g)
    for e, s in enumerate(singles):
        xe = x[e].detach().clone().requires_grad_()
        s(xe).backward(g[e])
        assert torch.equal(layer.weight.grad[e], s.weight.grad), "weight gradient"
        assert torch.equal(layer.bias.grad[e], s.bias.grad), "bias gradient"
        assert torch.equal(x.grad[e], xe.grad), "input gradient"


def test_a_shared_2d_input_reaches_every_member_and_one_member_reads_as_an_ordinary_layer():
    torch.manual_seed(1)
    layer = MemberLinear(8, 5, members=2)
    x = torch.randn(16, 8)
    y = layer(x)
    assert y.shape == (2, 16, 5)
    assert torch.equal(y[1], nn.functional.linear(x, layer.weight[1], layer.bias[1]))
    one = MemberLinear(8, 5)
    assert one(x).shape == (16, 5) and torch.equal(one(x), nn.functional.linear(x, one.weight[0], one.bias[0]))
    with pytest.raises(ValueError, match="3 members for a layer of 2"):
        member_linear(torch.randn(3, 4, 8), layer.weight, layer.bias)


def test_a_member_is_initialised_as_the_layer_alone():
    torch.manual_seed(2)
    alone = nn.Linear(12, 7)
    torch.manual_seed(2)
    member = MemberLinear(12, 7)
    assert torch.equal(member.weight[0], alone.weight) and torch.equal(member.bias[0], alone.bias)


def test_stacked_networks_compute_their_members_outputs_and_refuse_other_architectures():
    nets = []
    for seed in range(3):
        torch.manual_seed(seed)
        nets.append(mlp(6, 2, (32, 32), init="xavier_uniform"))
    stacked = stack_members(nets)
    assert members_of(stacked) == 3 and members_of(nets[0]) == 1
    x = torch.randn(3, 50, 6)
    with torch.no_grad():
        y = stacked(x)
        for e, net in enumerate(nets):
            assert torch.equal(y[e], net(x[e]))
    with pytest.raises(ValueError, match="differ in architecture"):
        stack_members([nets[0], mlp(6, 2, (16, 32))])


def test_each_member_of_an_equivariant_layer_is_equivariant_and_its_own_layer():
    layers = []
    for seed in range(3):
        torch.manual_seed(seed)
        layers.append(EquivariantLinear(REG * 2, REG * 3, init="xavier_normal", relu_input=True))
    stacked = stack_members(layers)
    assert stacked.theta.shape == (3, layers[0].n_params) and stacked.members == 3
    x = torch.randn(3, 40, 8)
    with torch.no_grad():
        y = stacked(x)
        for e, layer in enumerate(layers):
            assert torch.equal(y[e], layer(x[e]))
    for layer in layers:  # each member alone, as the stacked layer holds it
        assert equivariance_error(layer, REG * 2, REG * 3) < 1e-6
    torch.manual_seed(0)
    three = EquivariantLinear(REG * 2, REG * 3, init="xavier_normal", members=3)
    assert not torch.equal(three.theta[0], three.theta[1])  # independent draws, not one copied


@pytest.mark.parametrize("policy", ["plain", "equivariant", "partial"])
def test_the_twin_critic_is_bitwise_the_two_critics_it_was_built_from(policy):
    """One network of two members computes Q₁ and Q₂ of the two critics built alone, and their gradients."""
    from gisd.agents.methods import build_agent
    from gisd.agents.networks import split_twin
    from gisd.envs import make, symmetry_of
    from gisd.training.config import preset

    env = make("arena")
    sym = symmetry_of(env)
    cfg = preset("arena-metra" if policy == "plain" else "arena-gisd").override(
        policy=policy, hidden=(64, 64), partial_free_hidden=(32, 32)
    )
    torch.manual_seed(0)
    agent = build_agent(cfg, env.observation_space.shape, 2, sym, torch.device("cpu"))
    assert members_of(agent.critic) == 2 and members_of(agent.target) == 2
    q1, q2 = split_twin(agent.critic)
    g = torch.Generator().manual_seed(1)
    obs, a = torch.randn(64, env.observation_space.shape[0], generator=g) * 5, torch.rand(64, 2, generator=g) * 2 - 1
    z = nn.functional.normalize(torch.randn(64, agent.skill_dim, generator=g), dim=-1)
    q = agent.critic(obs, z, a)
    assert q.shape == (2, 64) and not torch.equal(q[0], q[1])  # two critics, not one twice
    assert torch.equal(q[0], q1(obs, z, a)) and torch.equal(q[1], q2(obs, z, a))
    y = torch.randn(64, generator=g)
    agent.critic.td_loss(obs, z, a, y).sum().backward()  # each member's loss
    (q1.td_loss(obs, z, a, y) + q2.td_loss(obs, z, a, y)).backward()
    for (name, p), p1, p2 in zip(agent.critic.named_parameters(), q1.parameters(), q2.parameters()):
        assert torch.equal(p.grad[0], p1.grad[0]) and torch.equal(p.grad[1], p2.grad[0]), name


def test_sac_refuses_a_critic_that_is_not_a_twin():
    from gisd.agents.networks import PlainActor, PlainCritic
    from gisd.agents.sac import SoftActorCritic

    with pytest.raises(ValueError, match="twin critics"):
        SoftActorCritic(
            PlainActor(4, 2, (8,)), PlainCritic(6, (8,)), discount=0.99, tau=0.005, alpha_init=0.1, target_entropy=-2.0
        )


def test_adam_steps_each_member_of_a_small_tensor_as_the_tensor_alone():
    # the fused CPU kernel rounds a full vector of numbers differently from its scalar tail, now and then: 16
    # members of a one-number bias (a critic's output), stepped whole, part from each member stepped alone
    # within 100 steps on AVX2 and AVX-512 CPUs (at step 31 on the CPU these tests were written on)
    from gisd.agents.sac import Adam

    g = torch.Generator().manual_seed(0)
    members = [torch.nn.Parameter(torch.randn(1, 1, generator=g)) for _ in range(16)]
    grads = [[torch.randn(1, 1, generator=g) for _ in members] for _ in range(100)]
    batched = torch.nn.Parameter(torch.cat([m.detach() for m in members]))
    alone = [Adam([m], 1e-2, torch.device("cpu")) for m in members]
    together = Adam([batched], 1e-2, torch.device("cpu"))
    for step in grads:
        for m, opt, grad in zip(members, alone, step):
            m.grad = grad
            opt.step()
        batched.grad = torch.cat(step)
        together.step()
    assert torch.equal(batched.detach(), torch.cat([m.detach() for m in members]))
    assert float(together.state[batched]["step"]) == len(grads)  # one step count, not one per member
    # the state dict is torch's own: a torch Adam loads it and steps on from the same moments
    plain = torch.optim.Adam([torch.nn.Parameter(batched.detach().clone())], lr=1e-2, fused=True)
    plain.load_state_dict(together.state_dict())
    state = plain.state_dict()["state"][0]
    assert torch.equal(state["exp_avg"], together.state[batched]["exp_avg"]) and float(state["step"]) == len(grads)


def test_adam_steps_whole_vector_tensors_as_torchs_fused_adam():
    from gisd.agents.sac import Adam

    g = torch.Generator().manual_seed(1)
    start = torch.randn(3, 32, generator=g)
    ours, theirs = torch.nn.Parameter(start.clone()), torch.nn.Parameter(start.clone())
    a, b = Adam([ours], 1e-2, torch.device("cpu")), torch.optim.Adam([theirs], lr=1e-2, fused=True)
    for _ in range(5):
        grad = torch.randn(3, 32, generator=g)
        ours.grad, theirs.grad = grad.clone(), grad.clone()
        a.step()
        b.step()
    assert torch.equal(ours.detach(), theirs.detach())
