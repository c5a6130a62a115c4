"""gisd: symmetry-aware unsupervised skill discovery (GISD) with METRA as a first-class baseline."""

__version__ = "0.1.0"
