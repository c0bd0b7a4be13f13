"""The one base of every error the pipeline raises for its users: a mistake in the input, a file of the
wrong kind, an output another run holds.

The command line catches :class:`PipelineError` in one place (``pipeline.cli.run``) and prints its
message as one line; every other exception is a bug and keeps its traceback. Each subclass names its
own stage's problems; ``exit_code`` is what the command exits with.
"""

from __future__ import annotations


class PipelineError(Exception):
    """A problem the user can fix; the message names it (the key, file, word or process)."""

    exit_code = 2


class UsageError(PipelineError):
    """A command-line option or argument that cannot be used as given: an empty value, a choice not offered, an
    input that is not there."""
