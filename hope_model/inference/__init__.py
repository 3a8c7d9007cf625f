"""hope-predict: a checkpoint or an ensemble of them on a dataset, with test-time augmentation, to challenge
submission files."""
