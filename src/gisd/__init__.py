"""gisd: symmetry-aware unsupervised skill discovery (GISD) with METRA as a first-class baseline.

    import gisd
    run = gisd.train("arena-gisd", seed=0, steps=20_000)   # a run folder, as `gisd train` makes it
    skills = gisd.load(run.folder)                          # its frozen skill policy: act, encode, skill space

See `gisd.api`.
"""

__version__ = "0.1.0"

__all__ = ["load", "train"]


def __getattr__(name: str):
    # `import gisd` stays light: torch and the rest load when the API is first used
    if name in __all__:
        from gisd import api

        return getattr(api, name)
    raise AttributeError(f"module 'gisd' has no attribute {name!r}")
