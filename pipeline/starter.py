"""``pvae init``: a new project's params file, the study's settings with a comment on every key."""

from __future__ import annotations

import os
import tempfile
from importlib import resources
from pathlib import Path

from pipeline.errors import UsageError


def starter_params() -> str:
    """The text of the params file a project starts from: the study's ``params.yaml``."""
    return (resources.files("pipeline.defaults") / "params.yaml").read_text()


def write_starter(folder: Path) -> Path:
    """Write ``folder/params.yaml`` (the folder made if needed); a file already there is never written over."""
    path = folder / "params.yaml"
    if path.exists() or path.is_symlink():
        raise UsageError(f"{path}: already exists; `pvae init` never writes over a file: move it away, or give "
                         "another folder")
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{folder}: not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".params-") as tmp:
        written = Path(tmp) / "params.yaml"
        written.write_text(starter_params())
        try:  # linked into place whole, and only where no file is: never over one made meanwhile
            os.link(written, path)
        except FileExistsError:
            raise UsageError(f"{path}: already exists; `pvae init` never writes over a file") from None
        except OSError:  # a file system without hard links: created only where none is, then written
            try:
                with open(path, "x") as stream:
                    stream.write(starter_params())
            except FileExistsError:
                raise UsageError(f"{path}: already exists; `pvae init` never writes over a file") from None
    return path
