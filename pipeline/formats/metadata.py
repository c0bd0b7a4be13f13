"""The schemas of a dataset's JSON metadata: ``meta/info.json``, ``meta/stats.json`` and ``meta/pvae.json``.

Every reader that checks a dataset (``pvae validate``, ``pvae view``) reads these files through
:func:`load`, which gives either the parsed model or one problem line naming the file and the first
wrong field (``meta/info.json: fps: must be a positive integer (got 'x')``), never an exception.
Types are strict: a number is not a string, ``true`` is not ``1``, a key of the wrong spelling is an
unknown field.

``info.json`` is LeRobot's ``DatasetInfo``, field by field (pipeline/formats/lerobot.py writes it);
``stats.json`` maps feature -> statistic -> a number or nested lists of numbers; ``pvae.json`` is
ours: a converted dataset's record (``source``, ``source_config_hash``, ``manifest_episodes``, and
``shard`` for a shard of pipeline/formats/shards.py) or an imported corpus's
(pipeline/formats/corpus.py: ``imported_corpus``, ``state_units``, ``action_is``), with the
``checksums`` and ``record_sha256`` the writer adds.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, RootModel, ValidationError, field_validator, model_validator
from pydantic.functional_validators import PlainValidator
from pydantic_core import PydanticCustomError

from pipeline.formats.lerobot import IMAGE_KEY, INDEX_KEYS, PVAE_INFO_PATH

INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"

# The dtypes of LeRobot's features: Hugging Face ``Value`` types, plus its images and videos.
DTYPES = frozenset({"image", "video", "string", "bool", "int8", "int16", "int32", "int64", "uint8", "uint16",
                    "uint32", "uint64", "float16", "float32", "float64"})
_HEX16 = re.compile(r"[0-9a-f]{16}")
_SHA256 = re.compile(r"[0-9a-f]{64}")
_RELATIVE = re.compile(r"README\.md|(?:data|meta|videos)/[A-Za-z0-9._-]+(?:/[A-Za-z0-9._-]+)*")


def _got(value: Any) -> str:
    """A short description of a JSON value, for a problem line."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict | list):
        try:
            text = json.dumps(value)
        except (TypeError, ValueError):
            text = ""
        return text if 0 < len(text) <= 40 else "an object" if isinstance(value, dict) else "a list"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _rule(wanted: str, test) -> PlainValidator:
    """A strict validator: ``test(value)`` or the problem ``must be <wanted> (got <value>)``."""
    def check(value: Any) -> Any:
        if not test(value):
            raise PydanticCustomError("pvae", "must be {wanted} (got {got})", {"wanted": wanted, "got": _got(value)})
        return value
    return PlainValidator(check)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return (_is_int(value) or isinstance(value, float)) and math.isfinite(value)


def _is_numbers(value: Any) -> bool:
    """A finite number, or a (nested) list of them."""
    return _is_number(value) or (isinstance(value, list) and all(_is_numbers(v) for v in value))


def _is_template(value: Any) -> bool:
    try:
        return isinstance(value, str) and value.format(chunk_index=0, file_index=0) != value
    except (KeyError, IndexError, ValueError, AttributeError):
        return False


Str = Annotated[str, _rule("a string", lambda v: isinstance(v, str))]
Name = Annotated[str, _rule("a non-empty string", lambda v: isinstance(v, str) and v != "")]
OptionalStr = Annotated[str | None, _rule("a string or null", lambda v: v is None or isinstance(v, str))]
PositiveInt = Annotated[int, _rule("a positive integer", lambda v: _is_int(v) and v > 0)]
Count = Annotated[int, _rule("a non-negative integer", lambda v: _is_int(v) and v >= 0)]
PositiveNumber = Annotated[float, _rule("a positive number", lambda v: _is_number(v) and v > 0)]
Numbers = Annotated[Any, _rule("a number or a list of numbers", _is_numbers)]
Shape = Annotated[list[int], _rule("a non-empty list of positive integers",
                                   lambda v: isinstance(v, list) and v != [] and all(_is_int(d) and d > 0 for d in v))]
Names = Annotated[Any, _rule("null, a list of strings or an object of lists of strings", lambda v: v is None or (
    isinstance(v, list) and all(isinstance(n, str) for n in v)) or (
    isinstance(v, dict) and all(isinstance(n, list) and all(isinstance(s, str) for s in n) for n in v.values())))]
Dtype = Annotated[str, _rule(f"one of {', '.join(sorted(DTYPES))}", lambda v: isinstance(v, str) and v in DTYPES)]
Words = Annotated[list[str], _rule("a non-empty list of non-empty strings", lambda v: isinstance(v, list) and v != [] and all(
    isinstance(w, str) and w != "" for w in v))]
ConfigHash = Annotated[str, _rule("16 lowercase hex digits, not all zeros (a config hash of `pvae simulate`)",
                                  lambda v: isinstance(v, str) and bool(_HEX16.fullmatch(v)) and v != "0" * 16)]
Sha256 = Annotated[str, _rule("a sha256 (64 lowercase hex digits)",
                              lambda v: isinstance(v, str) and bool(_SHA256.fullmatch(v)))]
Template = Annotated[str, _rule("a path template with {chunk_index} and {file_index}", _is_template)]
Split = Annotated[str, _rule("a range 'start:stop' of episodes", lambda v: isinstance(v, str) and bool(
    re.fullmatch(r"\d+:\d+", v)))]
RelativePath = Annotated[str, _rule(f"README.md or a relative path under data/, meta/ or videos/ (not {PVAE_INFO_PATH})", lambda v: isinstance(
    v, str) and bool(_RELATIVE.fullmatch(v)) and ".." not in v.split("/") and v != PVAE_INFO_PATH)]


class _Schema(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Feature(_Schema):
    """One feature of ``info.json``: its dtype, shape and the names of its dimensions."""

    dtype: Dtype
    shape: Shape
    names: Names = None
    info: Annotated[Any, _rule("an object", lambda v: isinstance(v, dict))] = None  # a video's (LeRobot)


class Info(_Schema):
    """``meta/info.json``: LeRobot v3.0's ``DatasetInfo``."""

    codebase_version: Str
    fps: PositiveInt
    features: dict[str, Feature]
    total_episodes: Count
    total_frames: Count
    total_tasks: Count
    chunks_size: PositiveInt
    data_files_size_in_mb: PositiveNumber
    video_files_size_in_mb: PositiveNumber
    data_path: Template
    video_path: OptionalStr
    robot_type: OptionalStr
    splits: dict[str, Split]

    @field_validator("features")
    @classmethod
    def _frame_columns(cls, features: dict[str, Feature]) -> dict[str, Feature]:
        missing = [key for key in INDEX_KEYS if key not in features]
        if missing:
            raise PydanticCustomError("pvae", "lacks {missing} (every frame's {keys})",
                                      {"missing": repr(missing[0]), "keys": ", ".join(INDEX_KEYS)})
        image = features.get(IMAGE_KEY)
        if image is not None and (image.dtype not in ("image", "video") or len(image.shape) != 3):
            raise PydanticCustomError("pvae", "{key} is not an image or video of shape [height, width, 3]",
                                      {"key": IMAGE_KEY})
        return features

    @model_validator(mode="after")
    def _video_path(self) -> Info:
        if any(f.dtype == "video" for f in self.features.values()) and not self.video_path:
            raise PydanticCustomError("pvae", "video_path: null, but a feature is a video", {})
        return self


class Stats(RootModel[dict[str, dict[str, Numbers]]]):
    """``meta/stats.json``: feature -> statistic (min, max, mean, std, count, q01..q99) -> values."""


class ShardRecord(_Schema):
    """``shard`` of a shard's ``meta/pvae.json`` (pipeline/formats/shards.py)."""

    index: Count
    count: PositiveInt
    first_episode: Count
    episodes: PositiveInt
    convert: dict[str, Any]  # the ConvertConfig of the shard, checked by the merge

    @model_validator(mode="after")
    def _index_below_count(self) -> ShardRecord:
        if self.index >= self.count:
            raise PydanticCustomError("pvae", "index {index} is not below count {count}",
                                      {"index": self.index, "count": self.count})
        return self


class _Record(_Schema):
    dataset: Name
    named_by: Literal["colour", "shape", "both"]
    objects: Words
    vocabulary: Words
    data_files: PositiveInt
    source: Name
    checksums: dict[RelativePath, Sha256]  # CHECKSUMS_KEY: of every other file, by relative path
    record_sha256: Sha256  # DIGEST_KEY: of this record's other fields (checksums.record_digest)


def _is_declared(value: Any) -> bool:
    return isinstance(value, dict) and value != {} and set(value) <= {"verbs", "colours", "shapes"} and all(
        isinstance(entries, dict) and all(isinstance(e, dict) for e in entries.values()) for entries in value.values())


class ConvertedRecord(_Record):
    """``meta/pvae.json`` of a dataset of ``pvae convert`` (or ``pvae merge-shards``)."""

    source_config_hash: ConfigHash
    manifest_episodes: PositiveInt
    shard: ShardRecord | None = None
    declared: Annotated[Any, _rule("an object of the project's own verbs, colours and shapes (pipeline.registry)",
                                   lambda v: v is None or _is_declared(v))] = None


class ImportedRecord(_Record):
    """``meta/pvae.json`` of an imported corpus (``pvae import-corpus``): no MCAP manifest behind it."""

    imported_corpus: Annotated[bool, _rule("true", lambda v: v is True)]
    state_units: Name
    action_is: Name


Record = ConvertedRecord | ImportedRecord


def read_json(root: Path, name: str) -> tuple[Any, str | None]:
    """The parsed JSON of ``root / name``, or None and one problem line naming it."""
    path = root / name
    try:
        return json.loads(path.read_bytes().decode()), None
    except FileNotFoundError:
        return None, f"{name}: missing"
    except OSError as err:
        return None, f"{name}: cannot be read ({err.strerror or err})"
    except UnicodeDecodeError:
        return None, f"{name}: not valid JSON (not UTF-8 text)"
    except json.JSONDecodeError as err:
        return None, f"{name}: not valid JSON ({err})"
    except RecursionError:
        return None, f"{name}: not valid JSON (nested too deeply)"


def check(name: str, value: Any, model: type[BaseModel]) -> tuple[Any, str | None]:
    """``value`` validated as ``model``, or None and one problem line: the file, the first wrong field, how."""
    if model is not Stats and not isinstance(value, dict):
        return None, f"{name}: not a JSON object (a JSON {_json_type(value)})"
    if model is Stats and not isinstance(value, dict):
        return None, f"{name}: not a JSON object of feature statistics (a JSON {_json_type(value)})"
    if model is ConvertedRecord and "imported_corpus" in value:
        model = ImportedRecord
    try:
        return model.model_validate(value), None
    except ValidationError as err:
        errors = err.errors(include_url=False)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        if errors[0]["type"] == "missing" and errors[0]["loc"] in (("checksums",), ("record_sha256",)):
            more += " (written before `pvae convert` recorded checksums: convert the dataset again)"
        return None, f"{name}: {_describe(errors[0])}{more}"


def load(root: Path, name: str, model: type[BaseModel]) -> tuple[Any, str | None]:
    """Read and check one metadata file: ``(model, None)`` or ``(None, problem line)``."""
    value, problem = read_json(root, name)
    if problem:
        return None, problem
    return check(name, value, model)


def load_info(root: Path) -> tuple[Info | None, str | None]:
    """``meta/info.json``."""
    return load(root, INFO_PATH, Info)


def read_record(root: Path) -> tuple[Any, ConvertedRecord | ImportedRecord | None, str | None]:
    """``meta/pvae.json``: its parsed JSON (None if unreadable), its record (a conversion's or an imported
    corpus's; None if wrong), and the problem line, if any."""
    value, problem = read_json(root, PVAE_INFO_PATH)
    if problem:
        if problem.endswith(": missing"):
            problem += " (written by `pvae convert` and `pvae import-corpus`; LeRobot's own tools do not write it)"
        return None, None, problem
    record, problem = check(PVAE_INFO_PATH, value, ConvertedRecord)
    return value, record, problem


def _json_type(value: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null"}.get(
        type(value), "number")


def _describe(error: dict[str, Any]) -> str:
    """One pydantic error as ``field: what is wrong``."""
    where = _location(error["loc"])
    kind = error["type"]
    if kind == "missing":
        what = "missing"
    elif kind == "extra_forbidden":
        what = "unknown field"
    elif kind in ("dict_type", "model_type", "model_attributes_type"):
        what = f"must be an object (got {_got(error['input'])})"
    elif kind == "literal_error":
        what = f"{error['msg'].replace('Input should be', 'must be')} (got {_got(error['input'])})"
    elif kind == "pvae":
        what = error["msg"]
    else:
        what = f"{error['msg'][:1].lower()}{error['msg'][1:]} (got {_got(error.get('input'))})"
    return f"{where}: {what}" if where else what


def _location(loc: tuple) -> str:
    """``features['observation.state'].shape[0]``: keys that are not plain names quoted."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", part):
            out += f".{part}" if out else part
        else:
            out += f"[{part!r}]"
    return out
