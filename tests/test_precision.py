"""Mixed precision (`precision="bf16"`) and the optimiser kernels.

Under bfloat16 autocast the hidden matmuls compute in bf16 while every network output, weight assembly,
group average and loss stays float32; equivariance stays exact because it lives in the weights' ties.
"""

import copy

import numpy as np
import pytest
import torch

from gisd.agents.networks import mlp
from gisd.agents.pe_sac import GroupAverage
from gisd.agents.sac import make_adam
from gisd.errors import UserError
from gisd.groups import CyclicGroup, regular_representation
from gisd.nn import EquivariantGaussianPolicy, EquivariantLinear, EquivariantMLP, InvariantMLP
from gisd.nn.members import member_linear
from gisd.training.config import Config
from test_agent import random_batch, small_agent, symmetry_errors

torch.set_num_threads(1)
BF16 = dict(device_type="cpu", dtype=torch.bfloat16)


def c4_networks():
    torch.manual_seed(0)
    G = CyclicGroup(4)
    reg, rot = regular_representation(G), G.irreps()[-1]
    rep_in = reg * 2
    return {
        "mlp": (mlp(8, 3, (64, 64)), 8),
        "equivariant_mlp": (EquivariantMLP(rep_in, reg + rot, hidden=(64, 64)), 8),
        "invariant_mlp": (InvariantMLP(rep_in, 1, hidden=(64, 64)), 8),
        "policy": (EquivariantGaussianPolicy(rep_in, reg, hidden=(64, 64)), 8),
    }


@pytest.mark.parametrize("name", ["mlp", "equivariant_mlp", "invariant_mlp", "policy"])
def test_outputs_are_float32_while_hidden_layers_compute_in_bf16(name):
    net, d = c4_networks()[name]
    x = torch.randn(32, d)
    with torch.no_grad():
        ref = net(x)
        with torch.autocast(**BF16):
            out = net(x)
    ref, out = (ref, out) if isinstance(ref, tuple) else ((ref,), (out,))
    for r, o in zip(ref, out):
        assert o.dtype == torch.float32
        # the hidden layers did run in bf16: the result moved, by about bf16's resolution and no more
        rel = float((o - r).abs().max() / r.abs().max().detach())
        assert 1e-6 < rel < 5e-2, rel


def test_weight_assembly_ignores_autocast():
    """A rotation by 60° is no signed permutation: W = Q_out (S ⊙ θ[I]) Q_inᵀ has real matmuls in it."""
    G = CyclicGroup(6)
    rot = G.irreps()[1]
    layer = EquivariantLinear(regular_representation(G) * 2, rot * 3)
    assert not layer.signed_permutation
    w_ref = layer.assemble()[0][0]
    layer.clear_cache()
    with torch.autocast(**BF16):
        w = layer.weight
    assert w.dtype == torch.float32 and torch.equal(w, w_ref)


def test_group_average_applies_the_group_exactly_under_autocast():
    G = CyclicGroup(4)
    avg = GroupAverage(regular_representation(G) * 2, None)
    seen = []
    x = torch.randn(5, 8)
    with torch.autocast(**BF16):
        avg(lambda gx: seen.append(gx) or gx.sum(-1, keepdim=True), x)
    gx = seen[0].view(4, 5, 8)
    assert gx.dtype == torch.float32
    for k, g in enumerate(G):
        assert torch.equal(gx[k], x @ torch.as_tensor((regular_representation(G) * 2)(g), dtype=torch.float32).T)


@pytest.mark.parametrize("policy", ["equivariant", "partial"])
def test_bf16_training_keeps_the_networks_exactly_symmetric(policy):
    agent, sym = small_agent(policy=policy, precision="bf16")
    assert agent.precision == "bf16"
    for i in range(5):
        out = agent.update(random_batch(64, 2, seed=i))
    assert all(torch.isfinite(v) for v in out.values())
    errs = symmetry_errors(agent, sym, random_batch(32, 2, seed=99))
    assert errs["phi"] < 1e-5 and errs["reward"] < 1e-5
    if policy == "equivariant":
        assert errs["log_prob"] < 1e-4 and errs["critic"] < 1e-4


def test_bf16_update_follows_the_fp32_update_closely():
    batches = [random_batch(64, 2, seed=i) for i in range(3)]
    runs = {}
    for precision in ("fp32", "bf16"):
        agent, _ = small_agent(precision=precision, hidden=(64, 64))
        runs[precision] = [agent.update(b) for b in batches][-1]
    for k in ("loss/phi", "loss/critic", "reward", "phi_step", "dual_lam"):
        a, b = float(runs["fp32"][k]), float(runs["bf16"][k])
        assert abs(a - b) <= 0.05 * abs(a) + 1e-3, (k, a, b)
    # and it is not the same computation (bf16 really ran)
    assert any(float(runs["fp32"][k]) != float(runs["bf16"][k]) for k in ("loss/critic", "loss/actor"))


def test_unknown_precision_is_refused():
    with pytest.raises(UserError, match="precision 'fp16'"):
        Config(precision="fp16").validate()
    with pytest.raises(ValueError, match="unknown precision"):
        small_agent(precision="half")


def test_adam_is_fused_on_cpu_and_stays_fused_after_loading_an_unfused_state():
    agent, _ = small_agent()
    assert all(g["fused"] for o in agent.optimizers.values() for g in o.param_groups)
    agent.update(random_batch(32, 2))
    state = copy.deepcopy(agent.training_state())  # as a checkpoint round trip gives it
    for o in state["optimizers"].values():  # a checkpoint written with the per-tensor loop
        for g in o["param_groups"]:
            g["fused"], g["foreach"] = None, None
    other, _ = small_agent()
    other.load_training_state(state)
    assert all(g["fused"] for o in other.optimizers.values() for g in o.param_groups)
    b = random_batch(32, 2, seed=5)
    torch.manual_seed(3)
    x = agent.update(b)
    torch.manual_seed(3)
    y = other.update(b)
    assert all(torch.allclose(x[k], y[k]) for k in x)


def test_fused_adam_takes_the_same_steps_as_the_loop():
    torch.manual_seed(0)
    p1 = torch.nn.Parameter(torch.randn(50))
    p2 = torch.nn.Parameter(p1.detach().clone())
    fused, loop = make_adam([p1], 1e-2, torch.device("cpu")), torch.optim.Adam([p2], lr=1e-2, foreach=False)
    for _ in range(20):
        for p, o in ((p1, fused), (p2, loop)):
            o.zero_grad()
            ((p - 1) ** 3).sum().backward()
            o.step()
    np.testing.assert_allclose(p1.detach().numpy(), p2.detach().numpy(), rtol=1e-5, atol=1e-6)


def test_cached_equivariant_weights_follow_a_fused_adam_step():
    """The fused kernel does not bump version counters; make_adam's hook must, or no-grad passes (targets,
    the reward of the just-updated φ, acting) would read stale cached weights."""
    G = CyclicGroup(4)
    layer = EquivariantLinear(regular_representation(G) * 2, regular_representation(G) * 3)
    opt = make_adam(layer.parameters(), 1e-1, torch.device("cpu"))
    x = torch.randn(7, 8)
    with torch.no_grad():
        before = layer(x)  # fills the cache
    layer(x).square().sum().backward()
    opt.step()
    with torch.no_grad():
        after = layer(x)
        W, b = layer.assemble()
    assert not torch.equal(after, before)
    assert torch.equal(after, member_linear(x, W, b))


def test_low_precision_weights_stay_in_the_commutant_and_pass_theta_its_gradient():
    G = CyclicGroup(4)
    rep_in, rep_out = regular_representation(G) * 4, regular_representation(G) * 3
    layer = EquivariantLinear(rep_in, rep_out)
    W_low, _ = layer.low_precision_weights(torch.bfloat16)
    assert W_low.dtype == torch.bfloat16
    for g in G:  # ρ_out(g) W ρ_in(g)ᵀ = W, exactly, after the cast
        P_out = torch.as_tensor(rep_out(g), dtype=torch.bfloat16)
        P_in = torch.as_tensor(rep_in(g), dtype=torch.bfloat16)
        assert torch.equal(P_out @ W_low @ P_in.T, W_low)
    x = torch.randn(64, rep_in.size)
    with torch.autocast(**BF16):
        layer(x).square().sum().backward()
    grad_low = layer.theta.grad.clone()
    layer.theta.grad = None
    layer(x).square().sum().backward()
    rel = float((grad_low - layer.theta.grad).norm() / layer.theta.grad.norm())
    assert grad_low.dtype == torch.float32 and rel < 2e-2, rel
    # one cast per parameter change: a second autocast pass reuses it, a parameter change renews it
    cached = layer._low[1]
    with torch.autocast(**BF16):
        layer(x)
    assert layer._low[1] is cached
    with torch.no_grad():
        layer.theta.add_(1.0)
    with torch.autocast(**BF16):
        layer(x)
    assert layer._low[1] is not cached


def test_phi_stays_float32_under_bf16():
    """φ's differences are the reward: a step of 0.01 at a position of 10 would not survive bf16 hidden
    activations. So the φ step of a bf16 run is the fp32 run's, bit for bit, while the SAC part differs."""
    b = random_batch(64, 2, seed=0)
    out = {}
    for precision in ("fp32", "bf16"):
        agent, _ = small_agent(precision=precision, hidden=(64, 64))
        torch.manual_seed(0)
        out[precision] = agent.update(b)
    for k in ("loss/phi", "loss/dual", "phi_step", "reward"):
        assert float(out["fp32"][k]) == float(out["bf16"][k]), k
    assert float(out["fp32"]["loss/critic"]) != float(out["bf16"]["loss/critic"])


CPUINFO_BF16 = "processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"
CPUINFO_AVX512_BF16 = "processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16\n"
CPUINFO_AVX2 = "processor\t: 0\nflags\t\t: fpu sse2 avx2 fma\n"


def test_auto_precision_stays_fp32_until_bf16_is_measured_to_learn_as_fp32(monkeypatch):
    from gisd.nn import precision

    monkeypatch.setattr(precision, "BF16_LEARNS_AS_FP32", None)  # before the measurement
    cpu = torch.device("cpu")
    assert precision.resolve_precision("fp32", cpu, CPUINFO_BF16) == ("fp32", "asked for")
    assert precision.resolve_precision("bf16", cpu, CPUINFO_AVX2) == ("bf16", "asked for")
    used, why = precision.resolve_precision("auto", cpu, CPUINFO_BF16)
    assert used == "fp32" and "amx_bf16" in why and "not yet measured" in why
    used, why = precision.resolve_precision("auto", cpu, CPUINFO_AVX2)
    assert used == "fp32" and "no bf16 units" in why
    monkeypatch.setattr(precision, "BF16_LEARNS_AS_FP32", True)  # once measured: bf16 where the units are
    assert precision.resolve_precision("auto", cpu, CPUINFO_BF16)[0] == "bf16"
    assert precision.resolve_precision("auto", cpu, CPUINFO_AVX2)[0] == "fp32"
    used, why = precision.resolve_precision("auto", cpu, CPUINFO_AVX512_BF16)  # bf16 matmuls slower there
    assert used == "fp32" and "no AMX" in why
    assert precision.resolve_precision("auto", cpu, "")[0] == "fp32"  # a CPU that cannot say has none
    with pytest.raises(ValueError, match="fp16"):
        precision.resolve_precision("fp16", cpu)


def test_a_run_records_the_precision_auto_chose_and_why(tmp_path, monkeypatch):
    import json

    from gisd.nn import precision
    from gisd.training.config import preset
    from gisd.training.trainer import Trainer

    cfg = preset("arena-metra").override(steps=800, threads=1, progress=False)
    assert cfg.precision == "auto"  # the default
    monkeypatch.setattr(precision, "bf16_units", lambda cpuinfo=None: ["amx_bf16"])
    monkeypatch.setattr(precision, "BF16_LEARNS_AS_FP32", None)
    with Trainer(cfg, tmp_path / "fp32") as t:
        assert t.learner.agent.precision == "fp32"
    data = json.loads((tmp_path / "fp32" / "provenance.json").read_text())
    assert data["precision"] == "fp32" and "not yet measured" in data["precision_reason"]
    monkeypatch.setattr(precision, "BF16_LEARNS_AS_FP32", True)
    with Trainer(cfg, tmp_path / "bf16") as t:
        assert t.learner.agent.precision == "bf16"  # the agent computes in what provenance.json says
    data = json.loads((tmp_path / "bf16" / "provenance.json").read_text())
    assert data["precision"] == "bf16" and "learn as fp32" in data["precision_reason"]


def test_the_bf16_verdict_is_the_committed_experiments():
    """BF16_LEARNS_AS_FP32 is what docs/results/precision's runs give under the test fixed before them: exact
    permutation tests of final coverage and AUC, bf16 against fp32, 4 seeds each of GISD and METRA on the maze;
    True when none of the 4 gives p < 0.05."""
    from pathlib import Path

    from gisd.evaluation import statistics as st
    from gisd.evaluation.report_runs import metric_series
    from gisd.nn import precision

    root = Path(__file__).resolve().parents[1] / "docs" / "results" / "precision"
    p_values = []
    for method in ("maze-gisd", "maze-metra"):
        per = {}
        for p in ("fp32", "bf16"):
            runs = sorted(d for d in (root / f"{method}-{p}").glob("seed*") if d.is_dir())
            assert len(runs) == 4, (method, p)
            curves = [metric_series(r, "coverage") for r in runs]
            assert all(x[-1] >= 300_000 for x, _ in curves)
            per[p] = [(y[-1], st.area_under_curve(x, y)) for x, y in curves]
        for j in (0, 1):
            test = st.permutation_test([v[j] for v in per["bf16"]], [v[j] for v in per["fp32"]])
            assert test.exact and test.floor == pytest.approx(2 / 70)
            p_values.append(test.p)
    assert precision.BF16_LEARNS_AS_FP32 is (min(p_values) >= 0.05)
