"""What every run folder needs, whichever loop writes it (the skill trainer, a downstream run):

- `lock`: the exclusive lock on the folder;
- `folder`: creating it, and which config a `--resume` may continue;
- `config`: the config fields every run shares, and config.json;
- `checkpoint`: crash-safe files and checkpoints, RNG states, the newest-usable fallback;
- `metrics`: metrics.csv and TensorBoard, trimmed back to the checkpoint on resume;
- `provenance`: provenance.json, what made the run;
- `device`: the device a run computes on;
- `streams`: the random streams a run seeds its episodes and evaluations from, one table;
- `loop`: the epoch loop over one record per seed, with its stop signals and checkpoint cadence.
"""

from gisd.runs.lock import RunLock, hold

__all__ = ["RunLock", "hold"]
