"""Declaring a MuJoCo robot's symmetry by joint and actuator names: the Ant's and the Quadruped's declarations,
written that way, give the very representations they had as index lists, and bad maps are refused by name."""

import numpy as np
import pytest

from gisd.envs.ant import ant_symmetry, load_ant_model, quarter_turn
from gisd.envs.named_symmetry import NamedGenerator, mirror, named_representations, part_matrices, turn
from gisd.envs.quadruped import QuadrupedStateEnv
from gisd.groups import CyclicGroup

# The generators as they were written by index, before the declarations were written by name.
ANT_STATE = (
    [1, 0, 2, 3, 5, 4, 6, 9, 10, 11, 12, 13, 14, 7, 8, 16, 15, 17, 19, 18, 20, 23, 24, 25, 26, 27, 28, 21, 22],
    [1, -1, 1, 1, 1, -1, 1, 1, -1, 1, 1, 1, -1, 1, 1, 1, -1, 1, 1, -1, 1, 1, -1, 1, 1, 1, -1, 1, 1],
)
ANT_ACTION = ([2, 3, 4, 5, 6, 7, 0, 1], [1, 1, 1, -1, 1, 1, 1, -1])
QUADRUPED_STATE = (
    [0, 1, 2, 3, 4, 5, 6, 11, 12, 13, 14, 7, 8, 9, 10, 19, 20, 21, 22, 15, 16, 17, 18, 23, 24, 25, 26, 27, 28, 33]
    + [34, 35, 36, 29, 30, 31, 32, 41, 42, 43, 44, 37, 38, 39, 40, 48, 49, 50, 45, 46, 47, 54, 55, 56, 51, 52, 53],
    [1, -1, 1, 1, -1, 1, -1, -1, 1, 1, 1, -1, 1, 1, 1, -1, 1, 1, 1, -1, 1, 1, 1, 1, -1, 1, -1, 1, -1, -1]
    + [1, 1, 1, -1, 1, 1, 1, -1, 1, 1, 1, -1, 1, 1, 1, -1, 1, 1, -1, 1, 1, -1, 1, 1, -1, 1, 1],
)
QUADRUPED_ACTION = ([3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8], [-1, 1, 1, -1, 1, 1, -1, 1, 1, -1, 1, 1])


def signed(rep, g):
    perm, signs = rep.signed_permutation(g)
    return perm.tolist(), signs.astype(int).tolist()


def test_the_ant_declared_by_names_is_the_ant_declared_by_indices():
    sym = ant_symmetry()
    r = sym.group.generators[0]
    assert signed(sym.state_rep, r) == ANT_STATE
    assert signed(sym.action_rep, r) == ANT_ACTION


def test_the_quadruped_declared_by_names_is_the_quadruped_declared_by_indices():
    env = QuadrupedStateEnv()
    sym = env.symmetry
    s = sym.group.generators[0]
    assert signed(sym.state_rep, s) == QUADRUPED_STATE
    assert signed(sym.action_rep, s) == QUADRUPED_ACTION
    assert signed(sym.obs_rep, s) == (QUADRUPED_STATE[0][:45], QUADRUPED_STATE[1][:45])


def test_a_sign_dropped_from_one_name_changes_that_joint_alone_and_breaks_the_group_law():
    joints = dict(quarter_turn().joints)
    joints["ankle_1"] = joints["ankle_1"].lstrip("-")  # ankle_1 -> ankle_2 had a minus sign
    model = load_ant_model()
    wrong, right = (part_matrices(model, NamedGenerator(turn(90), joints=j)) for j in (joints, quarter_turn().joints))
    changed = np.flatnonzero((wrong.state != right.state).any(axis=0)).tolist()
    a = model.joint("ankle_1")
    assert changed == [a.qposadr[0], model.nq + a.dofadr[0]]
    assert np.flatnonzero((wrong.ctrl != right.ctrl).any(axis=0)).tolist() == [3]  # ankle_1's motor
    with pytest.raises(ValueError, match="not a homomorphism"):
        named_representations(model, CyclicGroup(4), [NamedGenerator(turn(90), joints=joints)])


def test_the_free_joint_moves_as_vectors_pseudovectors_and_a_conjugated_quaternion():
    model = load_ant_model()
    m = part_matrices(model, NamedGenerator(mirror(0)))  # y -> -y, joints left alone
    assert np.diag(m.qpos)[:7].tolist() == [1, -1, 1, 1, -1, 1, -1]
    assert np.diag(m.qvel)[:6].tolist() == [1, -1, 1, -1, 1, -1]
    third = part_matrices(model, NamedGenerator(turn(120))).qpos[:2, :2]
    assert np.allclose(third, [[-0.5, -np.sqrt(3) / 2], [np.sqrt(3) / 2, -0.5]])


@pytest.mark.parametrize(
    "joints, message",
    [
        ({"hip_1": "hip_2"}, "both move onto 'hip_2'"),
        ({"hip_1": "knee_9"}, "no joint named 'knee_9'"),
        ({"root": "root"}, "moves with the plane"),
        ({"hip_1": "ankle_1", "ankle_1": "hip_1"}, None),
    ],
)
def test_bad_maps_are_refused_by_name(joints, message):
    model = load_ant_model()
    if message is None:  # hinges onto hinges is a valid map, even if it is no symmetry
        part_matrices(model, NamedGenerator(turn(0), joints=joints))
        return
    with pytest.raises(ValueError, match=message):
        part_matrices(model, NamedGenerator(turn(0), joints=joints))


def test_a_plane_map_that_is_not_orthogonal_is_refused():
    with pytest.raises(ValueError, match="orthogonal"):
        NamedGenerator(np.array([[1.0, 0.1], [0.0, 1.0]]))
