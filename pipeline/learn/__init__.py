"""Datasets and splits to tensors, the training loop and its checkpoints, evaluation in every direction,
execution in the simulator, and one-off translations."""
