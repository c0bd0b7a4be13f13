"""A stage replaces only what it wrote itself: the output folders of the pipeline and how each is known.

Every output a stage writes carries a marker of what wrote it: a raw recording its ``manifest.json``
(or, while a recording is unfinished, its episode files), a dataset its ``meta/info.json`` and
``meta/pvae.json``, a publish folder its ``.pvae-publish``, a model's weights their ``.json`` sidecar
(:func:`check_models`). Before a stage writes a folder, :func:`claimed`

- resolves the path once (a symlink is written through to its target, whose real path is also the
  lock's name, so two spellings of one folder share one lock);
- refuses an output that is the stage's own input, holds it, or lies inside it;
- takes the output's lock, then refuses anything at the path that the stage did not write: a file,
  a folder without the marker, or a marked folder holding something else (a user's notes). Nothing
  is touched by a refusal.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import PipelineError
from pipeline.files import output_lock


class OutputRefused(PipelineError):
    """The output path holds something the stage did not write, or is (part of) the stage's input."""


@dataclass(frozen=True)
class OutputKind:
    """A kind of output folder: what it is called, the files that mark it, the entries it may hold."""

    name: str  # "a dataset of `pvae convert`"
    markers: tuple[str, ...]  # each must exist (relative paths); any one of ``alternatives`` will do instead
    entries: tuple[str, ...]  # glob patterns of the top-level entries it may hold
    alternatives: tuple[str, ...] = ()

    def foreign(self, folder: Path) -> list[str]:
        """The top-level entries of ``folder`` that this kind never writes, sorted."""
        return sorted(p.name for p in folder.iterdir() if not any(fnmatch.fnmatchcase(p.name, g) for g in self.entries))

    def marked(self, folder: Path) -> bool:
        """Whether ``folder`` carries this kind's marker."""
        if all((folder / m).exists() for m in self.markers):
            return True
        return any(next(folder.glob(pattern), None) is not None for pattern in self.alternatives)


RAW = OutputKind("a recording of `pvae simulate`", ("manifest.json",),
                 ("manifest.json", "manifest.json.tmp", "episode_*.mcap", "episode_*.mcap.tmp"),
                 alternatives=("episode_*.mcap",))
DATASET = OutputKind("a dataset of `pvae convert`", ("meta/info.json", "meta/pvae.json"),
                     ("README.md", "data", "meta", "videos"))
PUBLISH = OutputKind("a folder of `pvae publish`", (".pvae-publish",),
                     (".pvae-publish", "README.md", "data", "meta", "videos"))


def resolved(path: str | Path) -> Path:
    """The real path of ``path``: absolute, every symlink of it and of its parents followed."""
    return Path(path).expanduser().resolve()


def check_place(out: Path, inputs: Iterable[Path], option: str = "--out") -> None:
    """Refuse an output that is one of the stage's inputs, holds one, or lies inside one (all resolved)."""
    for source in inputs:
        source = resolved(source)
        if out == source:
            raise OutputRefused(f"{option} {out}: is the stage's own input; give another folder")
        if out in source.parents:
            raise OutputRefused(f"{option} {out}: holds the stage's input {source}; give another folder")
        if source in out.parents:
            raise OutputRefused(f"{option} {out}: lies inside the stage's input {source}; give another folder")


def check_owned(out: Path, kind: OutputKind, option: str = "--out") -> None:
    """Refuse anything at ``out`` but nothing, an empty folder, or a folder of ``kind`` holding only its own entries."""
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir():
        raise OutputRefused(f"{option} {out}: is a file, not {kind.name}; nothing was written, give a folder")
    if not any(out.iterdir()):
        return
    if not kind.marked(out):
        raise OutputRefused(f"{option} {out}: holds files that are not {kind.name} ({_some(kind.foreign(out) or sorted(p.name for p in out.iterdir()))}); "
                            "nothing was touched, give a new or empty folder")
    foreign = kind.foreign(out)
    if foreign:
        raise OutputRefused(f"{option} {out}: is {kind.name} but also holds {_some(foreign)}, which it would delete; "
                            "nothing was touched, move them away or give another folder")


def check_models(weights: Iterable[Path]) -> None:
    """Refuse to write model weights over a file that no stage of ours wrote: one without its ``.json``
    sidecar beside it, or a folder where the weights or the sidecar would go."""
    for path in weights:
        sidecar = path.with_suffix(".json")
        for target in (path, sidecar):
            if target.is_dir():
                raise OutputRefused(f"{target}: is a folder where a model's file goes; nothing was written, move it")
        if path.exists() and not sidecar.is_file():
            raise OutputRefused(f"{path}: has no {sidecar.name} beside it, so no stage of ours wrote it; nothing was "
                                "written, move it away to train here")


@contextmanager
def claimed(path: str | Path, kind: OutputKind, inputs: Iterable[Path] = (), option: str = "--out") -> Iterator[Path]:
    """Hold the lock of the output ``path`` once it is known to be the stage's to write; yields its real path."""
    out = resolved(path)
    check_place(out, inputs, option)
    with output_lock(out):
        check_owned(out, kind, option)
        yield out


def _some(names: list[str]) -> str:
    shown = ", ".join(names[:3])
    return shown + (f" and {len(names) - 3} more" if len(names) > 3 else "")
