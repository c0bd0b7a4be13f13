"""What a dataset's writer records of its own bytes, so that any change since is found and named.

``meta/pvae.json`` is written last. It holds the sha256 of every other file of the dataset
(:data:`CHECKSUMS_KEY`: relative posix path -> hex digest, in path order) and the sha256 of its own
other fields (:data:`DIGEST_KEY`, of their canonical JSON: key order and layout are not part of it,
every value is). ``pvae validate`` checks both; which files a dataset has is the layout's to say
(``pipeline.formats.lerobot.checksummed_files``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

CHECKSUMS_KEY = "checksums"  # of meta/pvae.json: {relative path: sha256} of every other file of the dataset
DIGEST_KEY = "record_sha256"  # of meta/pvae.json: the sha256 of its other fields (record_digest)
WRITTEN_KEYS = (CHECKSUMS_KEY, DIGEST_KEY)  # what the writer adds to meta/pvae.json of itself, for this folder


def file_sha256(path: Path) -> str:
    """The sha256 (hex) of a file's bytes, read in blocks."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def checksums_of(root: Path, files: Iterable[Path]) -> dict[str, str]:
    """{relative posix path: sha256} of ``files`` below ``root``, sorted by path (so the record's bytes are
    deterministic)."""
    named = {p.relative_to(root).as_posix(): p for p in files}
    return {name: file_sha256(named[name]) for name in sorted(named)}


def record_digest(record: dict[str, Any]) -> str:
    """The sha256 of a record's fields but :data:`DIGEST_KEY`, as canonical JSON (sorted keys, no spaces)."""
    fields = {k: v for k, v in record.items() if k != DIGEST_KEY}
    return hashlib.sha256(json.dumps(fields, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def sealed(record: dict[str, Any], checksums: dict[str, str]) -> dict[str, Any]:
    """``record`` (any earlier seal dropped) with ``checksums`` and then its own digest, the last two keys."""
    out = {k: v for k, v in record.items() if k not in WRITTEN_KEYS}
    out[CHECKSUMS_KEY] = checksums
    out[DIGEST_KEY] = record_digest(out)
    return out
