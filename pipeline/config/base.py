"""What every section of the params shares: the strict model, the YAML reader, the one error, the config hash."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, SerializationInfo, ValidationError, model_serializer

from pipeline.errors import PipelineError


class ConfigError(PipelineError):
    """A problem with the params, with the key (or file) it is about in the message."""


EVERY_FIELD = "every_field"  # a dump context that keeps Strict.ADDED's fields: ``context={EVERY_FIELD: True}``


class Strict(BaseModel):
    """A params section: unknown keys, wrong types and a changed value after loading are errors."""

    # strict: "160" is not a width and "no" is not a boolean (an int is still a float)
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    ADDED: ClassVar[dict[str, Any]] = {}
    """Settings added after outputs were made with this section, each with the value that means "as before it
    existed": left out of the section's dumps while they hold it, so those outputs keep their manifests and config
    hashes (``fingerprint``)."""

    @model_serializer(mode="wrap")
    def _without_added_defaults(self, handler: Any, info: SerializationInfo) -> Any:
        data = handler(self)
        if (info.context or {}).get(EVERY_FIELD):  # every field, as written in params.yaml (the defaults' test)
            return data
        for key, before in self.ADDED.items():  # compared as JSON: a dump in JSON mode has text keys
            if isinstance(data, dict) and key in data and _as_json(data[key]) == _as_json(before):
                del data[key]
        return data


def _as_json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, but a key given twice in one mapping is an error, not the last value silently."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is given twice",
                                                        key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def read_yaml(path: Path) -> Any:
    """The YAML document of ``path``, refusing a key given twice in one mapping; a :class:`ConfigError` of one
    line (the file, the line and column, the problem) if it is not valid YAML."""
    try:
        return yaml.load(path.read_text(), Loader=_UniqueKeyLoader)  # noqa: S506 (a safe loader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        raise ConfigError(f"{path}: not valid YAML{where}: {err.problem or err.context}") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(err).split())}") from None


Engine = Literal["local", "ray"]

Range = Annotated[list[float], Field(min_length=2, max_length=2)]  # [low, high]


def validation_message(err: ValidationError, section: str = "") -> str:
    """Every problem of a failed validation in one line, each naming its dotted key (under ``section``)."""
    prefix = f"{section}." if section else ""
    return "; ".join(prefix + _describe(e) for e in err.errors())


RUNTIME_FIELDS = frozenset({"engine", "address", "shards"})  # where a stage runs, not what it makes


def fingerprint(*models: BaseModel) -> str:
    """A short stable hash of configs, stored with outputs so stale ones can be recognised (where a stage
    runs, ``RUNTIME_FIELDS``, is not part of it)."""
    blob = json.dumps([m.model_dump(mode="json", exclude=set(RUNTIME_FIELDS & set(type(m).model_fields)))
                       for m in models], sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _describe(error: dict[str, Any]) -> str:
    loc = ".".join(str(p) for p in error["loc"] if not str(p).startswith("function-after"))
    if error["type"] == "extra_forbidden":
        return f"{loc}: unknown key"
    message = error["msg"].removeprefix("Value error, ")
    if error["type"] in {"missing"}:
        return f"{loc}: required key is missing"
    got = error.get("input")
    shown = "" if isinstance(got, dict | list) or got is None else f" (got {got!r})"
    return f"{loc}: {message[:1].lower()}{message[1:]}{shown}" if loc else message
