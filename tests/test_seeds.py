"""S seeds trained as one batched agent are S single-seed agents: on the bit-identical path (`seed_identity`) the
same updates, bit for bit; on the plain path (the default) the same up to rounding, and deterministic; and each
seed exactly symmetric on both."""

import copy

import pytest
import torch

from gisd.agents.methods import build_agent
from gisd.agents.seeds import seed_state, stack_agents
from gisd.agents.symmetry import agent_symmetry_errors
from gisd.envs import make, symmetry_of
from gisd.groups import FourierSpace
from gisd.training.config import preset

ENV = make("arena")
SYM = symmetry_of(ENV)
OBS = ENV.observation_space.shape[0]
VARIANTS = {
    "metra": ("arena-metra", {}),
    "equivariant": ("arena-gisd", {}),
    "partial": ("arena-gisd", {"policy": "partial"}),
}


def single(name: str, seed: int):
    base, changes = VARIANTS[name]
    cfg = preset(base).override(hidden=(64, 64), partial_free_hidden=(32, 32), **changes)
    torch.manual_seed(seed)
    return build_agent(cfg, ENV.observation_space.shape, 2, SYM, torch.device("cpu"))


def batches(S: int, steps: int, skill_dim: int, B: int = 64):
    g = torch.Generator().manual_seed(7)
    for _ in range(steps):
        yield {
            "obs": torch.randn(S, B, OBS, generator=g) * 5,
            "next_obs": torch.randn(S, B, OBS, generator=g) * 5,
            "action": torch.rand(S, B, 2, generator=g) * 2 - 1,
            "skill": torch.nn.functional.normalize(torch.randn(S, B, skill_dim, generator=g), dim=-1),
            "done": (torch.rand(S, B, generator=g) < 0.1).float(),
        }


def trained(name: str, S: int = 3, steps: int = 2, precision: str = "fp32", exact: bool = True):
    """(the batched agent, the single agents) after the same `steps` updates, each seed with its own noise."""
    singles = [single(name, s) for s in range(S)]
    for a in singles:
        a.precision = precision  # bf16: autocast of the actor's and critics' hidden matmuls
    batched = stack_agents([copy.deepcopy(a) for a in singles], exact=exact)
    batched.generators = [torch.Generator().manual_seed(100 + s) for s in range(S)]
    for s, a in enumerate(singles):
        a.generators = [torch.Generator().manual_seed(100 + s)]
    metrics = []
    for batch in batches(S, steps, singles[0].skill_dim):
        mb = batched.update(batch)
        ms = [a.update({k: v[s] for k, v in batch.items()}) for s, a in enumerate(singles)]
        metrics.append((mb, ms))
    return batched, singles, metrics


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
@pytest.mark.parametrize("name", list(VARIANTS))
def test_a_batched_update_is_bitwise_the_seeds_single_updates(name, precision):
    batched, singles, metrics = trained(name, precision=precision)
    assert batched.precision == precision
    for s, a in enumerate(singles):
        state, ref = seed_state(batched, a, s), a.training_state()
        assert state["modules"].keys() == ref["modules"].keys()
        for k, v in ref["modules"].items():
            assert torch.equal(state["modules"][k], v), k
        for opt, o in ref["optimizers"].items():
            assert o["state"], opt  # Adam has moments to compare
            for i, fields in o["state"].items():
                for f, v in fields.items():
                    assert torch.equal(state["optimizers"][opt]["state"][i][f], v), (opt, i, f)
    for mb, ms in metrics:
        for key in ms[0]:
            assert [float(mb[key][s]) for s in range(len(ms))] == [float(m[key]) for m in ms], key


@pytest.mark.parametrize("S", [4, 8])
def test_batches_whose_small_tensors_fill_a_vector_are_still_bitwise_the_single_updates(S):
    # 4 seeds' 2-number biases make 8 numbers, a full AVX2 vector for the fused Adam kernel, 8 seeds' make 16,
    # a full AVX-512 one; a single run's 2 take the kernel's scalar path (gisd.agents.sac.Adam)
    for name in ("metra", "partial"):
        batched, singles, _ = trained(name, S=S, steps=3)
        for s, a in enumerate(singles):
            state = seed_state(batched, a, s)["modules"]
            for k, v in a.state_dict().items():
                assert torch.equal(state[k], v), (name, S, s, k)


def exact_flags(agent) -> set:
    """The paths an agent's layers of members and optimisers are on: {True} exact, {False} plain."""
    layers = {m.exact_members for m in agent.modules() if hasattr(type(m), "exact_members")}
    return layers | {o.by_member for o in agent.optimizers.values()}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_the_plain_batched_path_is_the_default_and_gives_each_seed_its_update_up_to_rounding(name):
    singles = [single(name, s) for s in range(3)]
    assert exact_flags(stack_agents([copy.deepcopy(a) for a in singles])) == {False}
    assert exact_flags(stack_agents([copy.deepcopy(a) for a in singles], exact=True)) == {True}
    assert exact_flags(singles[0]) == {True}  # a single agent is never on the plain path
    batched, singles, metrics = trained(name, steps=3, exact=False)
    # Adam steps a parameter by about ±lr whatever its gradient's size, so one whose gradient is at rounding
    # level may step the other way: up to rounding means within 2 lr a step here
    lr = singles[0].optimizers["actor"].param_groups[0]["lr"]
    for s, a in enumerate(singles):
        state = seed_state(batched, a, s)["modules"]
        for k, v in a.state_dict().items():
            torch.testing.assert_close(state[k], v, rtol=1e-4, atol=6 * lr, msg=lambda m, k=k: f"{name} {s} {k}: {m}")
    for mb, ms in metrics:
        for key in ms[0]:
            got = torch.stack([mb[key][s].float() for s in range(len(ms))])
            torch.testing.assert_close(got, torch.stack([m[key].float() for m in ms]), rtol=1e-4, atol=1e-5)


def test_the_plain_batched_path_is_deterministic():
    first, _, m1 = trained("partial", S=4, steps=3, exact=False)
    again, _, m2 = trained("partial", S=4, steps=3, exact=False)
    for (k, v), (k2, v2) in zip(first.state_dict().items(), again.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    assert all(torch.equal(a[0][k], b[0][k]) for a, b in zip(m1, m2) for k in a[0])


def test_the_seeds_differ_so_the_comparison_is_not_of_one_network_copied():
    batched, singles, _ = trained("metra", S=2, steps=1)
    w = batched.critic.head.net[0].weight
    assert w.shape[0] == 4 and not torch.equal(w[0], w[2]) and not torch.equal(w[0], w[1])


@pytest.mark.parametrize("name", ["equivariant", "partial"])
def test_every_seed_of_a_batched_gisd_agent_stays_symmetric(name):
    batched, singles, _ = trained(name, S=2, steps=2)
    space = FourierSpace.from_spec(SYM.group, "rot1")
    (batch,) = batches(1, 1, 2, B=32)
    batch = {k: v[0] for k, v in batch.items()}
    for s in range(2):
        one = single(name, 50)  # another seed's networks, overwritten by seed s of the batched agent
        one.load_training_state(seed_state(batched, one, s))
        errs = agent_symmetry_errors(one, SYM, space.representation, batch)
        assert errs["phi"] < 1e-5 and errs["reward"] < 1e-5
        if name == "equivariant":
            assert errs["log_prob"] < 1e-4 and errs["critic"] < 1e-4


def test_stacking_refuses_what_it_cannot_batch():
    batched, singles, _ = trained("metra", S=2, steps=0)
    with pytest.raises(ValueError, match="single-seed"):
        stack_agents([batched])
    with pytest.raises(ValueError, match="seed index 2"):
        seed_state(batched, singles[0], 2)
    with pytest.raises(ValueError, match="at least one"):
        stack_agents([])


# ---------------------------------------------------------------------------------------- seed-batched runs
import csv  # noqa: E402

from gisd.training.trainer import Trainer, seed_folder  # noqa: E402

TIMING = ("sps", "wall_time")


def tiny(name: str = "metra", **changes):
    base, variant = VARIANTS[name]
    # 4 epochs of 800 steps, updates from the third on, coverage evaluated after each
    return preset(base).override(
        steps=3200,
        eval_every=1,
        grad_steps=10,
        hidden=(64, 64),  # wide enough for the batched products of member_linear
        partial_free_hidden=(32, 32),
        threads=1,
        progress=False,
        **variant,
        **changes,
    )


def rows(folder):
    with open(folder / "metrics.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)]


def train_alone(cfg, out, resume=False):
    with Trainer(cfg, out, resume=resume) as t:
        t.run()


def first_difference(got: list[dict], want: list[dict]) -> tuple[int, str, str, str] | None:
    for i, (g, w) in enumerate(zip(got, want)):
        for k in w:
            if g[k] != w[k]:
                return i, k, g[k], w[k]
    return None


@pytest.mark.parametrize("name", list(VARIANTS))
def test_each_seed_of_a_batched_run_is_bitwise_the_seed_trained_alone(tmp_path, name):
    """With seed_identity, collection, updates and evaluation batched over seeds give each seed the metrics.csv
    of the seed alone, every digit: the epoch-0 row and four epochs, with updates."""
    cfg = tiny(name, seed_identity=True)
    with Trainer(cfg, tmp_path / "batch", seeds=[3, 5]) as batch:
        batch.run()
    for s in (3, 5):
        train_alone(cfg.override(seed=s), tmp_path / f"alone{s}")
        got, want = rows(seed_folder(tmp_path / "batch", s)), rows(tmp_path / f"alone{s}")
        assert len(got) == 5 and want[-1]["loss/critic"]
        assert first_difference(got, want) is None, (s, first_difference(got, want))


def test_a_batched_run_takes_its_path_from_seed_identity_and_the_plain_one_repeats_itself(tmp_path):
    cfg = tiny("partial")
    assert cfg.seed_identity is False
    runs = []
    for i, identity in enumerate((False, False, True)):
        with Trainer(cfg.override(seed_identity=identity), tmp_path / f"batch{i}", seeds=[3, 5]) as batch:
            assert exact_flags(batch.learner.agent) == {identity}
            batch.run()
        runs.append([rows(seed_folder(tmp_path / f"batch{i}", s)) for s in (3, 5)])
    assert runs[0] == runs[1]  # the plain path, twice: the same metrics, every digit
    for plain, exact in zip(runs[0], runs[2]):  # and the exact path's up to rounding, while it is small
        for key in ("loss/phi", "loss/critic", "loss/actor"):
            got, want = float(plain[2][key]), float(exact[2][key])  # the first epoch with updates
            assert got == pytest.approx(want, rel=1e-3, abs=1e-5), key


def test_a_seed_of_a_batched_run_resumes_alone_on_its_own_stream(tmp_path):
    cfg = tiny(seed_identity=True)
    with Trainer(cfg.override(steps=2400), tmp_path / "batch", seeds=[0, 1]) as batch:
        batch.run()
    train_alone(cfg.override(seed=1), seed_folder(tmp_path / "batch", 1), resume=True)
    train_alone(cfg.override(seed=1), tmp_path / "alone")
    assert rows(seed_folder(tmp_path / "batch", 1)) == rows(tmp_path / "alone")


@pytest.mark.parametrize("poisoned", [0, 1, 2])  # the first seed, a middle one, the last
def test_a_seed_that_turns_non_finite_stops_alone_and_the_others_finish(tmp_path, cli, monkeypatch, poisoned):
    from gisd.agents.skill_discovery import SkillAgent

    update, calls = SkillAgent.update, []

    def poison(self, batch):
        out = update(self, batch)
        calls.append(1)
        if self.seeds and len(calls) == 15:  # in the second epoch of updates, epoch 3
            with torch.no_grad():  # member 2k: seed k's first twin
                self.critic.head.net[0].weight[2 * poisoned].fill_(float("nan"))
        return out

    monkeypatch.setattr(SkillAgent, "update", poison)
    out = tmp_path / "batch"
    seeds = ["0", "1", "2"]
    rc, stdout, err = cli(
        ["train", "--preset", "arena-metra", "--seeds", *seeds, "--out", str(out), "--no-progress", "--set"]
        + ["steps=4000", "grad_steps=10", "hidden=32,32", "threads=1", "checkpoint_every=1"]
    )
    assert rc == 1
    assert f"seed {poisoned} stopped: non-finite" in err and "the other seeds go on" in err, err
    assert err.strip().splitlines()[-1] == f"gisd train: stopped: seed {poisoned}", err
    for s in {0, 1, 2} - {poisoned}:  # at their own budget, learning from their own learning_starts
        assert f"done: seed {s}, 4,000 env steps" in stdout, stdout
        got = rows(out / f"seed{s}")
        assert [r["epoch"] for r in got] == [str(e) for e in range(6)]
        assert [bool(r["loss/critic"]) for r in got] == [False, False, True, True, True, True]
    assert [r["epoch"] for r in rows(out / f"seed{poisoned}")] == [str(e) for e in range(3)]  # stopped in epoch 3
    for path in (out / f"seed{poisoned}").glob("ckpt_*.pt"):
        state = torch.load(path, weights_only=False)
        assert all(torch.isfinite(t).all() for t in state["agent"]["modules"].values() if t.is_floating_point()), path


def test_seed_sets_that_cannot_run_are_refused_before_any_work(tmp_path, cli, monkeypatch):
    base = ["train", "--preset", "arena-metra", "--no-progress", "--set", "steps=800", "threads=1"]
    rc, _, err = cli(base + ["--seeds", "0", "1", "0", "--out", str(tmp_path / "a")])
    assert rc == 2 and "--seeds lists 0 more than once" in err
    rc, _, err = cli(base + ["--seed", "1", "--seeds", "0", "--out", str(tmp_path / "a")])
    assert rc == 2 and "not allowed with argument --seed" in err
    assert not (tmp_path / "a").exists()
    # memory for one buffer, not for four
    import gisd.training.buffer as buffer

    one = Trainer(tiny(), tmp_path / "probe")
    need = one.records[0].buffer.nbytes
    one.close()
    monkeypatch.setattr(buffer, "available_memory_bytes", lambda: int(2 * need))
    rc, _, err = cli(base + ["--seeds", "0", "1", "2", "3", "--out", str(tmp_path / "m")])
    assert rc == 2 and "4 replay buffers" in err and "(one per seed)" in err, err
    monkeypatch.undo()
    # a resume with another seed set
    assert cli(base + ["--seeds", "0", "1", "--out", str(tmp_path / "r")])[0] == 0
    rc, _, err = cli(base + ["--seeds", "0", "2", "--resume", "--out", str(tmp_path / "r")])
    assert rc == 2 and "holds the seeds [0, 1]; --seeds gave [0, 2]" in err, err
    rc, _, err = cli(base + ["--seeds", "0", "--resume", "--out", str(tmp_path / "r" / "seed0")])
    assert rc == 2 and "is a single run, not a folder of seeds" in err, err
