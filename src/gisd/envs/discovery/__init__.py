"""Finding a MuJoCo robot's symmetry from its model (`gisd find-symmetry`).

1. `propose`: the plane's turns by 2π/k and vertical mirrors that carry the kinematic tree onto itself, each
   with the signed permutation (or orthogonal map) it induces on qpos, qvel, the actuators and activations;
   what the model fails to match exactly is listed with it.
2. `observe`: the observation's map under each candidate, fitted over sampled states.
3. `prove`: each candidate's cyclic subgroup run through the checker (`gisd.envs.checker`).
4. `group`: the proved ones closed under composition and named C_N or D_N.
5. `declaration`: the importable module declaring what was found, by joint and actuator names.
"""

from gisd.envs.discovery.access import MujocoStateAccess
from gisd.envs.discovery.search import Finding, declared_base, find_symmetry

__all__ = ["Finding", "MujocoStateAccess", "declared_base", "find_symmetry"]
