"""`find_symmetry` on the robots: the Ant is D4 (its declared C4 among it), the state Quadruped keeps its flip
and gains a half turn, an Ant with one changed gear keeps only the mirror through that leg, Gymnasium's Humanoid
misses its mirror by two joint parameters, and the HalfCheetah has only the identity."""

import importlib
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from gisd.envs.ant import AntD4Env, AntEnv, ant_d4_symmetry, ant_symmetry
from gisd.envs.checker import check_symmetry
from gisd.envs.discovery import declared_base, find_symmetry
from gisd.envs.quadruped import QuadrupedStateEnv


def by_label(finding):
    return {v.candidate.label: v for v in finding.verdicts}


@pytest.fixture(scope="module")
def ant():
    env = AntEnv()
    finding = find_symmetry(env)
    yield env, finding
    env.close()


def test_the_ant_is_d4_found_in_a_minute_with_its_declared_quarter_turn(ant):
    env, finding = ant
    assert finding.group.name == "D4" and finding.elements == 8
    assert len(finding.candidates) == 7 and len(finding.proved) == 7
    assert all(not v.candidate.mismatches for v in finding.verdicts)
    assert finding.seconds < 60
    r, s = finding.generators
    assert (r.label, s.label) == ("turn 90°", "mirror 0°")
    declared = ant_symmetry(env.model)
    g = declared.group.generators[0]
    assert np.array_equal(r.state, declared.state_rep(g)) and np.array_equal(r.action, declared.action_rep(g))
    assert np.array_equal(r.obs, declared.obs_rep(g))
    assert dict(finding.named[0].joints)["ankle_1"] == "-ankle_2"


def test_the_ants_d4_declaration_is_the_group_found_and_holds(ant):
    env, finding = ant
    declared = ant_d4_symmetry(env.model)
    for g, found in zip(declared.group.generators, finding.generators):
        assert np.array_equal(declared.state_rep(g), found.state) and np.array_equal(
            declared.action_rep(g), found.action
        )
        assert np.array_equal(declared.xy_rep(g), found.plane)
    report = check_symmetry(AntD4Env(), samples=8, reset_samples=200)
    assert report.ok and report.group == "D4", report.format()


def test_the_written_declaration_imports_and_passes_the_checker(ant, tmp_path, monkeypatch):
    env, finding = ant
    path = tmp_path / "ant_found.py"
    path.write_text(finding.module(*declared_base(env), horizon=200))
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("ant_found")
    try:
        found = module.AntEnvD4()
        assert found.symmetry.group.name == "D4" and found.symmetry.skill_irreps == "rot1"
        report = check_symmetry(found, samples=8, reset_samples=100)
        assert report.ok, report.format()
        r = found.symmetry.group.generators[0]
        assert np.array_equal(found.symmetry.state_rep(r), finding.generators[0].state)
    finally:
        sys.modules.pop("ant_found", None)


def test_an_ant_with_one_changed_gear_keeps_only_the_mirror_through_that_leg():
    env = AntEnv()
    m = env.model
    motor = next(a for a in range(m.nu) if m.actuator_trnid[a, 0] == m.joint("hip_1").id)
    m.actuator_gear[motor, 0] = 100.0
    finding = find_symmetry(env, samples=16, resets=100)
    assert finding.group.name == "D1" and [e.label for e in finding.generators] == ["mirror 45°"]
    broken = [v for v in finding.verdicts if not v.proved]
    assert len(broken) == 6
    for v in broken:
        assert any("gear 100" in x or "±100" in x for x in v.candidate.mismatches), v.candidate.mismatches
        worst = v.worst()
        assert worst["check"] == "step state" and worst["error"] > 1e-3
    assert "gear 150 ≠ ±100" in finding.format()


def test_the_state_quadruped_keeps_its_flip_and_gains_the_half_turn():
    env = QuadrupedStateEnv()
    finding = find_symmetry(env, samples=8, resets=50)
    assert finding.group.name == "D2"
    proved = {v.candidate.label for v in finding.proved}
    assert proved == {"turn 180°", "mirror 0°", "mirror 90°"}
    flip = by_label(finding)["mirror 0°"].candidate.parts
    s = env.symmetry.group.generators[0]
    assert np.array_equal(flip.state, env.symmetry.state_rep(s)) and np.array_equal(
        flip.ctrl, env.symmetry.action_rep(s)
    )
    # the eyes mark the front: they only matter to pixels, so the half turn holds on the state alone
    assert all("eye" in x for x in by_label(finding)["turn 180°"].candidate.mismatches)


@pytest.fixture(scope="module")
def humanoid():
    env = gym.make("Humanoid-v5")
    yield env
    env.close()


def test_the_humanoids_mirror_fails_by_its_hip_armature_and_knee_stiffness(humanoid):
    finding = find_symmetry(humanoid, samples=8, resets=50)
    assert finding.group.order == 1
    mirror = by_label(finding)["mirror 0°"]
    assert not mirror.proved and mirror.worst()["check"] == "step state"
    assert sorted(mirror.candidate.mismatches) == [
        "joint left_hip_y → right_hip_y: armature differs",
        "joint left_knee → right_knee: stiffness differs",
        "joint right_hip_y → left_hip_y: armature differs",
        "joint right_knee → left_knee: stiffness differs",
    ]
    assert finding.nearest()[0] is mirror


def test_the_humanoid_made_equal_on_both_sides_is_mirror_symmetric_up_to_its_solver(humanoid):
    m = humanoid.unwrapped.model
    m.dof_armature[m.joint("left_hip_y").dofadr[0]] = m.dof_armature[m.joint("right_hip_y").dofadr[0]]
    m.jnt_stiffness[m.joint("left_knee").id] = 0.0
    mujoco.mj_setConst(m, humanoid.unwrapped.data)  # the constraint weights read the armature at compile time
    # PGS sweeps the left and right joint limits in one fixed order: the mirrored step agrees to ~1e-5, not 1e-6
    finding = find_symmetry(humanoid, samples=8, resets=50, tol=1e-4)
    assert finding.group.name == "D1" and not by_label(finding)["mirror 0°"].candidate.mismatches


def test_the_half_cheetah_has_only_the_identity_and_its_nearest_candidate_swaps_its_legs():
    env = gym.make("HalfCheetah-v5")
    finding = find_symmetry(env, samples=8, resets=50)
    env.close()
    assert finding.group.order == 1 and "only the identity" in finding.format()
    assert [c.label for c in finding.trivial] == ["mirror 0°"]  # its own plane: the identity on the state
    nearest = finding.nearest()[0]
    assert nearest.candidate.label == "turn 180°" and dict(nearest.candidate.generator.joints)["bthigh"] == "-fthigh"
    assert nearest.worst()["error"] > 1e-2
