"""The registry of what descriptions name and the simulator makes: verbs by their motion, colours, shapes.

The built-in entries are data, ``pipeline/defaults/registry.yaml``, not tables in code. A project declares more in
its params (the sections ``verbs``, ``colours`` and ``shapes``, with the same fields), and ``pipeline.config`` adds
them here when it loads the file, before any dataset is checked against them. One process runs one project, so
the tables are the process's: ``pipeline.language`` reads its words from them and ``pipeline.sim`` its motions and
objects. A process started for a stage's workers is given the same declarations (:func:`declared`, then
:func:`declare` in the worker, ``pipeline.engines``).

A word is one token (lower case, digits and ``-``) and names one thing: a declared verb, colour or shape may not
reuse a word or a synonym of any other entry, and a built-in entry cannot be declared again otherwise than it is.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from pipeline.errors import PipelineError

Direction = Literal["away", "towards", "outwards", "inwards", "left", "right"]
Profile = Literal["min_jerk", "constant"]
TABLES = ("verbs", "colours", "shapes")
WORD = re.compile(r"^[a-z][a-z0-9-]*$")
PYBULLET_DATA = "pybullet_data/"  # a URDF path that starts so is one of the files pybullet ships


class RegistryError(PipelineError):
    """A declared verb, colour or shape that cannot be added (its table, word and problem named)."""


class _Entry(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)  # as the params: "0.03" is no distance

    synonym: str = Field(description="the word's one synonym (alternatives 1-7 of a description use it)")

    @field_validator("synonym")
    @classmethod
    def _one_token(cls, word: str) -> str:
        return _token(word)


class VerbSpec(_Entry):
    """A verb by its motion: the hand approaches the target on the side opposite ``direction`` and moves it so."""

    direction: Direction = Field(description="where the target moves, seen from the robot: away, towards, "
                                 "outwards / inwards (from the row's middle; the middle object counts as left "
                                 "of it), left or right")
    travel: float | None = Field(None, gt=0, le=0.15, description="distance the hand travels past first contact "
                                 "(m); null: simulate.trajectory.travel")
    profile: Profile = Field("min_jerk", description="timing of the stroke: min_jerk (smooth start and stop) or "
                             "constant (one speed throughout)")


class ColourSpec(_Entry):
    """A colour word and the shade objects of that colour have."""

    rgb: list[float] = Field(min_length=3, max_length=3, description="red, green and blue, each in [0, 1]")

    @field_validator("rgb")
    @classmethod
    def _unit(cls, rgb: list[float]) -> list[float]:
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise ValueError(f"each of red, green and blue must lie in [0, 1] (got {rgb})")
        return rgb

    @property
    def rgba(self) -> tuple[float, float, float, float]:
        return (*self.rgb, 1.0)


class Part(BaseModel):
    """One pybullet primitive of a shape, placed from the table top (x forward, y left, z up; m)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)

    box: list[float] | None = Field(None, min_length=3, max_length=3, description="half extents")
    cylinder: list[float] | None = Field(None, min_length=2, max_length=2, description="radius and height")
    sphere: list[float] | None = Field(None, min_length=1, max_length=1, description="radius")
    at: list[float] = Field(min_length=3, max_length=3)
    euler: list[float] = Field([0.0, 0.0, 0.0], min_length=3, max_length=3)
    shade: float = Field(1.0, ge=0, le=1, description="multiplies the object's colour, for contrast between parts")

    @model_validator(mode="after")
    def _one_primitive(self) -> Part:
        given = [kind for kind in ("box", "cylinder", "sphere") if getattr(self, kind) is not None]
        if len(given) != 1:
            raise ValueError(f"a part is one of box, cylinder or sphere (got {', '.join(given) or 'none'})")
        if any(v <= 0 for v in self.size):
            raise ValueError(f"a {self.kind}'s sizes must be above 0 (got {self.size})")
        return self

    @property
    def kind(self) -> str:
        return next(kind for kind in ("box", "cylinder", "sphere") if getattr(self, kind) is not None)

    @property
    def size(self) -> tuple[float, ...]:
        return tuple(getattr(self, self.kind))


class ShapeSpec(_Entry):
    """A shape: built from primitives (``parts`` and ``collision``), or loaded from a URDF file (``urdf``)."""

    parts: list[Part] | None = Field(None, min_length=1, description="the primitives the camera sees")
    collision: list[float] | None = Field(None, min_length=3, max_length=3, description="half extents of the "
                                          "upright box that moves it (m)")
    urdf: str | None = Field(None, description="a URDF file of one link: relative to the folder the command runs "
                             f"in (the project's), or '{PYBULLET_DATA}...' for one that pybullet ships; its own "
                             "collision model moves it")
    scale: float = Field(1.0, gt=0, le=10, description="a URDF's size factor (its globalScaling)")

    @model_validator(mode="after")
    def _one_source(self) -> ShapeSpec:
        if self.urdf is None and (self.parts is None or self.collision is None):
            raise ValueError("a shape needs either a urdf file, or parts and collision")
        if self.urdf is not None and (self.parts is not None or self.collision is not None):
            raise ValueError("a shape is a urdf file or parts and collision, not both")
        if self.urdf is not None:
            _check_urdf(self.urdf_file)
        return self

    @property
    def urdf_file(self) -> Path:
        """The URDF file (pybullet's own data folder for a ``pybullet_data/`` path)."""
        if self.urdf.startswith(PYBULLET_DATA):
            import pybullet_data

            return Path(pybullet_data.getDataPath()) / self.urdf.removeprefix(PYBULLET_DATA)
        return Path(self.urdf)

    def files_digest(self) -> str:
        """A hash of the URDF and of every file it names (its meshes): an edited mesh is another shape."""
        if self.urdf is None:
            return ""
        return _files_digest(str(self.urdf_file.resolve()))


SPECS: dict[str, type[_Entry]] = {"verbs": VerbSpec, "colours": ColourSpec, "shapes": ShapeSpec}

VERB_SPECS: dict[str, VerbSpec] = {}
COLOUR_SPECS: dict[str, ColourSpec] = {}
SHAPE_SPECS: dict[str, ShapeSpec] = {}
SPEEDS: dict[str, str] = {}
"""The live tables of specs: the built-in entries, then the project's, in the order declared (``language``'s
``VERBS``, ``COLOURS`` and ``SHAPES`` are their words' synonyms, :data:`SYNONYMS`)."""
_TABLES: dict[str, dict[str, Any]] = {"verbs": VERB_SPECS, "colours": COLOUR_SPECS, "shapes": SHAPE_SPECS}

SYNONYMS: dict[str, dict[str, str]] = {name: {} for name in TABLES}
"""Each table's word -> synonym, kept with the table (``pipeline.language``'s word tables are these)."""

_BUILT_IN: dict[str, frozenset[str]] = {}


def declare(verbs: Mapping[str, Any] | None = None, colours: Mapping[str, Any] | None = None,
            shapes: Mapping[str, Any] | None = None, *, section: str = "") -> None:
    """Add a project's entries (specs or their params mappings); one that is already there as given is kept. All
    are checked before any is added, so a refused declaration adds nothing."""
    checked = {name: _checked(name, dict(table or {}), section) for name, table in
               (("verbs", verbs), ("colours", colours), ("shapes", shapes))}
    taken, new = _words_taken(), []
    for table, entries in checked.items():
        for word, spec in entries.items():
            if _TABLES[table].get(word) == spec:
                continue
            where = f"{section}{table}.{word}"
            if word in _TABLES[table]:
                kind = "a built-in" if word in _BUILT_IN[table] else "already a declared"
                raise RegistryError(f"{where}: {kind} {table[:-1]} of other settings; choose another word")
            for token in (word, spec.synonym):
                if token in taken:
                    raise RegistryError(f"{where}: {token!r} is already a word of {taken[token]}; every word and "
                                        "synonym names one thing")
            taken |= {word: f"{table}.{word}", spec.synonym: f"{table}.{word}"}
            new.append((table, word, spec))
    for table, word, spec in new:
        _TABLES[table][word] = spec
        SYNONYMS[table][word] = spec.synonym


def declare_recorded(entries: Mapping[str, Mapping[str, Any]] | None, source: str) -> None:
    """Declare what a recording lists as its declared entries (a manifest's or dataset's ``declared``): so a process
    that has not loaded the project's params (the viewer) reads it, and one that has (the converter) is refused if
    the params now declare those words otherwise than they were recorded."""
    if not entries:
        return
    tables = {table: {word: {k: v for k, v in spec.items() if k != "files" and v is not None}
                      for word, spec in (entries.get(table) or {}).items()} for table in TABLES}
    try:
        declare(**tables)
    except RegistryError as err:
        raise RegistryError(f"{source}: recorded with other verbs, colours or shapes than declared here ({err})") from None


def declared() -> dict[str, dict[str, dict[str, Any]]]:
    """The project's entries (not the built-in ones) as params mappings: what a worker process declares."""
    return {table: {word: spec.model_dump(exclude_defaults=True) for word, spec in _TABLES[table].items()
                    if word not in _BUILT_IN[table]} for table in TABLES}


def declared_used(verbs: list[str], colours: list[str], shapes: list[str]) -> dict[str, dict[str, Any]]:
    """The declared entries among these words, with each URDF's file digest: what a dataset's hash covers besides
    its params (empty for a dataset of built-in words only, whose hash it leaves as it was)."""
    used = {}
    for table, words in (("verbs", verbs), ("colours", colours), ("shapes", shapes)):
        entries = {w: _TABLES[table][w] for w in words if w in _TABLES[table] and w not in _BUILT_IN[table]}
        if entries:
            used[table] = {w: {**spec.model_dump(mode="json"), **({"files": spec.files_digest()}
                               if isinstance(spec, ShapeSpec) and spec.urdf else {})} for w, spec in entries.items()}
    return used


def is_built_in(table: str, word: str) -> bool:
    return word in _BUILT_IN[table]


@contextmanager
def scoped() -> Iterator[None]:
    """The tables as they are now, restored afterwards (a test declaring entries of its own)."""
    saved = {table: dict(entries) for table, entries in _TABLES.items()}
    try:
        yield
    finally:
        for table, entries in _TABLES.items():
            entries.clear()
            entries.update(saved[table])
            SYNONYMS[table].clear()
            SYNONYMS[table].update({w: s.synonym for w, s in saved[table].items()})


def _checked(table: str, entries: dict[str, Any], section: str) -> dict[str, _Entry]:
    out = {}
    for word, value in entries.items():
        where = f"{section}{table}.{word}"
        if not isinstance(word, str) or not WORD.match(word):
            raise RegistryError(f"{where}: a word is one lower-case token of letters, digits and '-'")
        try:
            out[word] = value if isinstance(value, SPECS[table]) else SPECS[table].model_validate(value)
        except ValidationError as err:
            problem = err.errors()[0]
            key = ".".join(str(p) for p in problem["loc"])
            raise RegistryError(f"{where}{'.' + key if key else ''}: "
                                f"{problem['msg'].removeprefix('Value error, ')}") from None
        if out[word].synonym == word:
            raise RegistryError(f"{where}.synonym: must differ from the word itself")
    return out


def _words_taken() -> dict[str, str]:
    taken = {}
    for table, entries in _TABLES.items():
        for word, spec in entries.items():
            taken[word] = taken[spec.synonym] = f"{table}.{word}"
    for adverb, synonym in SPEEDS.items():
        taken[adverb] = taken[synonym] = "the speeds"
    return taken


def _token(word: str) -> str:
    if not WORD.match(word):
        raise ValueError(f"{word!r} is not one lower-case token of letters, digits and '-'")
    return word


def _check_urdf(path: Path) -> None:
    """A URDF of one link whose every named file is there: else one line naming the file."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ValueError(f"urdf: no such file {path}") from None
    except (OSError, ET.ParseError) as err:
        raise ValueError(f"urdf: {path} is not a readable URDF ({err})") from None
    links = root.findall("link")
    if len(links) != 1:
        raise ValueError(f"urdf: {path} has {len(links)} links; a shape is one rigid body (one link)")
    for name in sorted({element.get("filename") for element in root.iter() if element.get("filename")}):
        if not (path.parent / name).is_file():
            raise ValueError(f"urdf: {path} names {name!r}, which is not there (a path relative to the URDF's folder)")


@cache
def _files_digest(urdf: str) -> str:
    path = Path(urdf)
    digest = hashlib.sha256(path.read_bytes())
    for name in sorted(set(re.findall(r'filename="([^"]+)"', path.read_text()))):
        digest.update(name.encode() + (path.parent / name).read_bytes())  # every one is there: _check_urdf
    return digest.hexdigest()[:16]


def _load_built_in() -> None:
    text = (resources.files("pipeline.defaults") / "registry.yaml").read_text()
    data = yaml.safe_load(text)
    SPEEDS.update(data["speeds"])
    for table in TABLES:
        for word, value in data[table].items():
            spec = SPECS[table].model_validate(value)
            _TABLES[table][word] = spec
            SYNONYMS[table][word] = spec.synonym
        _BUILT_IN[table] = frozenset(data[table])


_load_built_in()
