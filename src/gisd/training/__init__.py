"""Running skill discovery: configuration and presets, the replay buffer, the loop, checkpoints."""
