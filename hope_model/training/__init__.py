"""hope-train: the configuration, the data it streams, the loop (`train`), its losses, optimizer and schedule,
validation, greedy SWA, checkpoints of a run and torchrun's process group."""
