"""The learners: METRA and GISD on one skill-discovery core, with SAC and its (partially) equivariant variants."""
