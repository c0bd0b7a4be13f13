"""Datasets and splits to tensors, the training loop, evaluation and execution in the simulator."""
