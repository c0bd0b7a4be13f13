"""How a stage reports its progress without knowing who shows it.

A stage is handed a :data:`Tracker`: it opens a task with a label and a total (``None``: unknown)
and gets back the function to call with each increment. The command line passes one that draws
progress bars (``pipeline.ui.tracker``); a test or a notebook passes :func:`silent`.
"""

from __future__ import annotations

from collections.abc import Callable

Advance = Callable[[int], None]
Tracker = Callable[[str, "int | None"], Advance]


def silent(label: str, total: int | None) -> Advance:
    """A tracker that shows nothing."""
    return lambda n: None
