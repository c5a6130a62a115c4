"""Exactly equivariant networks: layers confined to the commutant, MLPs, policy heads, pixel encoders."""

from gisd.nn.cache import AssembledModule
from gisd.nn.check import act, equivariance_error
from gisd.nn.conv import FlipEquivariantCNN, FlipEquivariantConv2d, PixelEncoder, image_flip
from gisd.nn.linear import EquivariantLinear
from gisd.nn.mlp import EquivariantMLP, GroupPooling, InvariantMLP, hidden_representation
from gisd.nn.policy import TANH_CORRECTIONS, EquivariantGaussianPolicy, tanh_gaussian_log_prob, tanh_gaussian_sample

__all__ = [
    "AssembledModule",
    "EquivariantGaussianPolicy",
    "EquivariantLinear",
    "EquivariantMLP",
    "FlipEquivariantCNN",
    "FlipEquivariantConv2d",
    "GroupPooling",
    "InvariantMLP",
    "PixelEncoder",
    "act",
    "equivariance_error",
    "hidden_representation",
    "image_flip",
    "TANH_CORRECTIONS",
    "tanh_gaussian_log_prob",
    "tanh_gaussian_sample",
]
