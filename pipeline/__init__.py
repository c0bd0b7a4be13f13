"""PVAE pipeline: simulate, convert, learn and report the paired-VAE robot language study."""

__version__ = "0.1.0"
