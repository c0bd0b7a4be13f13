"""The paper's published numbers (Özdemir et al. 2022, Tables 3, 4 and 5), to print beside ours.

Percentages as published; Table 3 values are mean ± std over 4 folds.
"""

from __future__ import annotations

TABLE3: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    # method -> experiment -> side -> (mean, std), action→language accuracy in %
    "prae-regular": {"exp1a": {"train": (33.33, 1.31), "test": (33.56, 3.03)},
                     "exp1b": {"train": (33.64, 1.13), "test": (33.3, 0.98)},
                     "exp1c": {"train": (68.36, 2.12), "test": (65.28, 2.45)}},
    "pvae-regular": {"exp1a": {"train": (66.6, 1.31), "test": (65.28, 6.05)},
                     "exp1b": {"train": (69.60, 0.46), "test": (61.57, 2.01)},
                     "exp1c": {"train": (80.71, 1.41), "test": (73.15, 1.87)}},
    "pvae-cs": {"exp1a": {"train": (100.0, 0.0), "test": (90.28, 4.61)},
                "exp1b": {"train": (100.0, 0.0), "test": (100.0, 0.0)},
                "exp1c": {"train": (95.99, 3.74), "test": (92.13, 2.83)}},
}
"""Table 3: action→language translation accuracy at sentence level."""

EXPERIMENT1_METHODS = ("prae-regular", "pvae-regular", "prae-cs", "pvae-cs")
"""The methods of Experiments 1a–1c, in the tables' order: the paper's three and PRAE + channel-separated CAE,
which it does not run (it tells the VAE's share from the CAE's)."""

METHOD_TITLES = {"prae-regular": "PRAE + regular CAE", "pvae-regular": "PVAE + regular CAE",
                 "prae-cs": "PRAE + channel-separated CAE",
                 "pvae-cs": "PVAE + channel-separated CAE", "pvae-bert-cs": "PVAE-BERT + channel-separated CAE",
                 "prae-original": "PRAE, the authors' features", "pvae-original": "PVAE, the authors' features",
                 "pvae-bert-original": "PVAE-BERT, the authors' features"}

EXPERIMENT_TITLES = {"exp1a": "Experiment 1a (3 colours)", "exp1b": "Experiment 1b (6 colours)",
                     "exp1c": "Experiment 1c (6 shapes)", "exp2": "Experiment 2 (6 colours, paper split)",
                     "original-exp1b": "their 6 colours, 4 folds", "original-exp1c": "their 6 shapes, 4 folds",
                     "original-exp2": "their 6 colours, paper split"}

TABLE4: dict[str, dict[str, tuple[float, int, int]]] = {
    # method -> direction -> (test accuracy %, true, false)
    "pvae-cs": {"action_to_language": (100.0, 216, 0), "language_to_language": (100.0, 216, 0)},
    "pvae-bert-cs": {"action_to_language": (97.22, 210, 6), "language_to_language": (80.56, 174, 42)},
}
"""Table 4: sentence translation accuracy of PVAE-BERT and PVAE (test set, 216 items)."""

TABLE5: dict[str, float] = {
    "standard": 80.56, "changed_word_order": 80.56, "full_command": 81.02, "please_full_command": 81.94,
    "full_command_please": 81.48, "changed_order_full_command_please": 81.48, "polite_request": 79.63,
}
"""Table 5: PVAE-BERT language→language accuracy (%) per kind of description."""

CORPUS: dict[str, tuple[str, dict[str, str]]] = {
    # our experiment on the authors' corpus -> (the paper's experiment on that data, our method -> the paper's
    # method with the same model and features: their corpus holds channel-separated CAE features)
    "original-exp1b": ("exp1b", {"pvae-original": "pvae-cs"}),
    "original-exp1c": ("exp1c", {"pvae-original": "pvae-cs"}),
    "original-exp2": ("exp2", {"pvae-original": "pvae-cs", "pvae-bert-original": "pvae-bert-cs"}),
}
"""Where the paper reports a number for the same model on the same recordings."""
