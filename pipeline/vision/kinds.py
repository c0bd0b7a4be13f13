"""The CAE kinds by name: what the command line checks before torch loads (pipeline/numerics.py)."""

from __future__ import annotations

from pipeline.errors import PipelineError

KINDS = ("regular", "channel_separated")


class CaeError(PipelineError):
    """A CAE that cannot be built, loaded or probed as asked; the message names the kind or file."""


def normalise_kind(kind: str) -> str:
    """'channel-separated' (the CLI's spelling) or 'channel_separated' (file names) -> the latter."""
    kind = kind.replace("-", "_")
    if kind not in KINDS:
        raise CaeError(f"unknown CAE kind {kind!r}; choose 'regular' or 'channel-separated'")
    return kind
