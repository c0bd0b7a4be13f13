"""Damaged, mixed-up or hand-edited datasets met by ``pvae validate`` and ``pvae view`` as a user runs them:
every metadata file read through its schema (pipeline/formats/metadata.py), the provenance checked against the
manifest, and every file's bytes against the checksums recorded when it was written. Each problem is one line
naming the file (and the field); never a traceback, never a numpy warning.

The last test mutates the metadata at random (hypothesis) and asserts that every mutation that changes what a
reader reads is reported, and that no other is."""

from __future__ import annotations

import json
import shutil
import tempfile
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.config import ConvertConfig, SimulateConfig
from pipeline.formats.convert import convert_dataset
from pipeline.formats.lerobot import data_files, dataset_checksums, read_pvae_info
from pipeline.formats.validate import validate_dataset
from pipeline.sim.dataset import simulate_dataset
from tests.conftest import small_dataset_config
from tests.faults.common import run_pvae

pytestmark = pytest.mark.versions  # run again on Python 3.12 beside LeRobot (.ci/run)

SMALL_FILES = ConvertConfig(data_file_size_mb=0.2)  # the small_lerobot fixture's: several data files
DATA_0 = "data/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def other_seed(tmp_path_factory) -> Path:
    """The small dataset's recording with another seed: the same episodes, another config hash."""
    out = tmp_path_factory.mktemp("other-seed") / "raw"
    simulate_dataset("small", small_dataset_config(seed=8), SimulateConfig(), out)
    return out


def _copy(source: Path, tmp_path: Path, name: str = "dataset") -> Path:
    out = tmp_path / name
    shutil.copytree(source, out)
    return out


def _edit_json(path: Path, change) -> None:
    path.write_text(json.dumps(change(json.loads(path.read_text())), indent=4) + "\n")


def _validate(root: Path, *args: str):
    """``pvae validate ROOT ARGS`` as a user runs it; returns the run and its problem lines."""
    result = run_pvae("validate", str(root), *args)
    assert "Traceback" not in result.stdout + result.stderr, result.stderr[-3000:]
    assert "Warning" not in result.stderr, result.stderr[-3000:]  # numpy's divide-by-zero and the like
    return result, [line[4:] for line in result.stderr.splitlines() if line.startswith("  - ")]


def _one_problem(root: Path, *args: str) -> str:
    """The one problem line of an invalid dataset (exit 1)."""
    result, problems = _validate(root, *args)
    assert result.returncode == 1 and len(problems) == 1, result.stderr
    assert f"{root}: 1 problem(s)" in result.stderr
    return problems[0]


def _rewrite(path: Path, change) -> None:
    pq.write_table(change(pq.read_table(path)), path)


def _set_column(table: pa.Table, name: str, values) -> pa.Table:
    index = table.column_names.index(name)
    return table.set_column(index, table.schema.field(index), pa.array(values, table.schema.field(index).type))


def _float_column_changed(name: str, change):
    """A data file's float32 column ``name`` with ``change(array as uint32 bits)`` applied."""
    def rewrite(table: pa.Table) -> pa.Table:
        values = np.array(table[name].to_pylist(), np.float32)
        change(values.view(np.uint32))
        return _set_column(table, name, values.tolist())
    return rewrite


# -- 1. every metadata file through one schema ------------------------------------------------------------------


def _set(key, value):
    return lambda data: {**data, key: value}


@pytest.mark.parametrize(("name", "change", "line"), [
    ("meta/info.json", lambda d: [], "meta/info.json: not a JSON object (a JSON list)"),
    ("meta/info.json", _set("fps", None), "meta/info.json: fps: must be a positive integer (got null)"),
    ("meta/info.json", _set("fps", "x"), "meta/info.json: fps: must be a positive integer (got 'x')"),
    ("meta/info.json", _set("fps", 0), "meta/info.json: fps: must be a positive integer (got 0)"),
    ("meta/info.json", _set("features", "x"), "meta/info.json: features: must be an object (got 'x')"),
    ("meta/info.json", lambda d: {k: v for k, v in d.items() if k != "total_frames"},
     "meta/info.json: total_frames: missing"),
    ("meta/stats.json", lambda d: [], "meta/stats.json: not a JSON object of feature statistics (a JSON list)"),
    ("meta/stats.json", lambda d: {**d, "action": {**d["action"], "mean": "x"}},
     "meta/stats.json: action.mean: must be a number or a list of numbers (got 'x')"),
    ("meta/pvae.json", lambda d: [1], "meta/pvae.json: not a JSON object (a JSON list)"),
    ("meta/pvae.json", lambda d: "x", "meta/pvae.json: not a JSON object (a JSON string)"),
    ("meta/pvae.json", lambda d: {}, "meta/pvae.json: dataset: missing (and 9 more)"),
    ("meta/pvae.json", _set("source_config_hash", "0" * 16), "meta/pvae.json: source_config_hash: must be 16 "
     "lowercase hex digits, not all zeros (a config hash of `pvae simulate`) (got '0000000000000000')"),
], ids=["info-list", "fps-null", "fps-text", "fps-zero", "features-text", "no-total-frames", "stats-list",
        "stats-text", "pvae-list", "pvae-text", "pvae-empty", "pvae-zero-hash"])
def test_metadata_of_the_wrong_shape_is_one_line_naming_the_file_and_field(small_lerobot, tmp_path, name, change,
                                                                           line):
    root = _copy(small_lerobot, tmp_path)
    _edit_json(root / name, change)
    assert _one_problem(root) == line


@pytest.mark.parametrize(("name", "damage", "line"), [
    ("meta/pvae.json", lambda p: p.unlink(), "meta/pvae.json: missing (written by `pvae convert` and `pvae "
     "import-corpus`; LeRobot's own tools do not write it)"),
    ("meta/info.json", lambda p: p.write_bytes(p.read_bytes()[:100]), "meta/info.json: not valid JSON ("),
    ("meta/stats.json", lambda p: p.write_bytes(b"\xff" + p.read_bytes()), "meta/stats.json: not valid JSON "
     "(not UTF-8 text)"),
], ids=["pvae-missing", "info-truncated", "stats-not-utf8"])
def test_a_missing_or_unparsable_metadata_file_is_one_line(small_lerobot, tmp_path, name, damage, line):
    root = _copy(small_lerobot, tmp_path)
    damage(root / name)
    assert _one_problem(root).startswith(line)


def test_a_dataset_written_before_checksums_is_told_to_convert_again(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)
    _edit_json(root / "meta/pvae.json", lambda d: {k: v for k, v in d.items() if k not in ("checksums", "record_sha256")})
    assert _one_problem(root) == ("meta/pvae.json: checksums: missing (and 1 more) (written before `pvae convert` "
                                  "recorded checksums: convert the dataset again)")


def test_a_reordered_or_reformatted_pvae_json_is_the_same_record(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)
    record = json.loads((root / "meta/pvae.json").read_text())
    (root / "meta/pvae.json").write_text(json.dumps(dict(reversed(list(record.items()))), indent=1))
    result, problems = _validate(root)
    assert result.returncode == 0 and problems == [], result.stderr


# -- 2. provenance -------------------------------------------------------------------------------------------


def test_raw_of_another_seed_is_a_provenance_problem_naming_both_hashes(small_lerobot, other_seed):
    ours = read_pvae_info(small_lerobot)["source_config_hash"]
    theirs = json.loads((other_seed / "manifest.json").read_text())["config_hash"]
    assert ours != theirs
    line = _one_problem(small_lerobot, "--raw", str(other_seed))
    assert line == (f"meta/pvae.json: source_config_hash {ours} is not the config_hash {theirs} of "
                    f"{other_seed / 'manifest.json'}: converted from another recording or other settings")


def test_the_recorded_source_recorded_again_with_another_seed_is_a_provenance_problem(small_dataset, other_seed,
                                                                                      tmp_path):
    raw = _copy(small_dataset, tmp_path, "raw")
    root = tmp_path / "dataset"
    convert_dataset(raw, root, SMALL_FILES)
    shutil.rmtree(raw)
    shutil.copytree(other_seed, raw)  # `pvae simulate` again into the folder the dataset was converted from
    line = _one_problem(root)  # no --raw: the manifest of the source recorded in meta/pvae.json
    assert line.startswith("meta/pvae.json: source_config_hash ") and str(raw / "manifest.json") in line


def test_a_manifest_whose_count_is_not_its_episodes_is_named(small_lerobot, small_dataset, tmp_path):
    raw = _copy(small_dataset, tmp_path, "raw")
    _edit_json(raw / "manifest.json", _set("num_episodes", 5))
    assert _one_problem(small_lerobot, "--raw", str(raw)) == \
        f"manifest: {raw / 'manifest.json'}: num_episodes is 5 but 6 episodes are listed; run `pvae simulate` for " \
        "this folder again"


# -- 3. content checksums ------------------------------------------------------------------------------------


def test_every_writer_records_the_checksums_of_every_other_file_in_path_order(small_lerobot, tmp_path):
    from pipeline.formats.corpus import import_corpus
    from tests.formats.test_corpus import make_corpus

    make_corpus(tmp_path / "corpus", tmp_path / "patterns", recordings=("201207",), n_patterns=4)
    corpus = tmp_path / "original"
    import_corpus(tmp_path / "corpus", corpus, tmp_path / "features.parquet", "original",
                  patterns_dir=tmp_path / "patterns")
    for root in (small_lerobot, corpus):  # a merge of shards is byte for byte small_lerobot (tests/formats/test_shards.py)
        record = read_pvae_info(root)
        files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
        assert list(record["checksums"]) == sorted(set(files) - {"meta/pvae.json"}), root
        assert record["checksums"] == dataset_checksums(root) and list(record)[-2:] == ["checksums", "record_sha256"]
        assert "shard" not in record and validate_dataset(root) == []


def test_a_shard_records_its_own_checksums_and_the_merge_its_own(small_dataset, small_lerobot, tmp_path):
    from pipeline.formats.shards import Shard, merge_shards

    shards = [tmp_path / f"shard-{k}" for k in range(2)]
    for k, folder in enumerate(shards):
        convert_dataset(small_dataset, folder, SMALL_FILES, shard=Shard(k, 2))
        assert read_pvae_info(folder)["checksums"] == dataset_checksums(folder) and validate_dataset(folder) == []
    merge_shards(shards, tmp_path / "merged")
    assert (tmp_path / "merged/meta/pvae.json").read_bytes() == (small_lerobot / "meta/pvae.json").read_bytes()


def test_a_one_bit_flip_in_one_float32_names_the_data_file(small_lerobot, tmp_path):
    """The lowest bit of one joint angle: within every statistic's tolerance, found by the checksum alone."""
    root = _copy(small_lerobot, tmp_path)

    def flip(bits):
        bits[7, 2] ^= 1
    _rewrite(root / DATA_0, _float_column_changed("observation.state", flip))
    assert _one_problem(root) == (f"{DATA_0}: content differs from the checksum recorded when it was written "
                                  "(a byte changed since)")


def test_a_flipped_bit_in_a_page_header_is_one_line_naming_the_data_file(small_lerobot, tmp_path):
    """pyarrow's message for a damaged page header spans three lines; the problem is still one."""
    root = _copy(small_lerobot, tmp_path)
    content = bytearray((root / DATA_0).read_bytes())
    content[4] ^= 1  # the first byte after the magic "PAR1": the first page's header
    (root / DATA_0).write_bytes(bytes(content))
    problems = validate_dataset(root)
    assert problems and all("\n" not in p for p in problems), problems
    assert any(p.startswith(f"{DATA_0}: row group 0 cannot be read") for p in problems), problems


def test_a_changed_byte_is_blamed_on_the_data_file_not_on_the_statistics(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)

    def change(bits):
        bits[3, 0] ^= 0xFF << 16  # a whole byte of the exponent: the statistics no longer match the frames
    _rewrite(root / DATA_0, _float_column_changed("action", change))
    assert _one_problem(root).startswith(f"{DATA_0}: content differs from the checksum")


def test_a_file_missing_or_not_in_the_checksums_is_named(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)
    victim = data_files(root)[1]
    victim.unlink()
    result, problems = _validate(root)
    name = victim.relative_to(root).as_posix()
    assert result.returncode == 1 and problems[0].startswith(f"{name}: missing"), problems
    assert sum(name in p for p in problems) == 1, problems  # once, with the episodes meta/episodes puts in it
    root = _copy(small_lerobot, tmp_path, "extra")
    shutil.copy(data_files(root)[-1], root / "data/chunk-000/file-009.parquet")
    result, problems = _validate(root)
    assert result.returncode == 1 and problems[0] == ("data/chunk-000/file-009.parquet: not in the checksums of "
                                                      "meta/pvae.json (not written with this dataset)"), problems
    root = _copy(small_lerobot, tmp_path, "no-tasks")
    (root / "meta/tasks.parquet").unlink()
    assert _one_problem(root) == "meta/tasks.parquet: missing"


# -- 4. pvae view ---------------------------------------------------------------------------------------------


def _view(*args: str):
    result = run_pvae("view", *args)
    assert result.returncode == 2 and "Traceback" not in result.stdout + result.stderr, result.stderr[-3000:]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def test_view_of_an_info_json_of_the_wrong_shape_names_the_file(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)
    (root / "meta/info.json").write_text("[]")
    line = _view(str(root), "--save", str(tmp_path / "x.rrd"))
    assert line == f"error: {root / 'meta/info.json'}: not a JSON object (a JSON list)"


def test_view_of_a_damaged_image_names_the_data_file(small_lerobot, tmp_path):
    root = _copy(small_lerobot, tmp_path)

    def damage(table):
        cells = table["observation.images.head"].to_pylist()
        cells[3]["bytes"] = b"\x89PNG\r\n\x1a\n but no image"
        return _set_column(table, "observation.images.head", cells)
    _rewrite(root / DATA_0, damage)
    line = _view(str(root), "--episode", "0", "--save", str(tmp_path / "x.rrd"))
    assert line.startswith(f"error: {root / DATA_0}: image of episode 0 frame 3 does not decode"), line
    assert not (tmp_path / "x.rrd").exists()


def test_view_save_under_a_plain_file_names_the_save_path(small_lerobot, tmp_path):
    (tmp_path / "plain").write_text("not a folder")
    save = tmp_path / "plain" / "episode.rrd"
    line = _view(str(small_lerobot), "--save", str(save))
    assert line == f"error: --save {save}: {tmp_path / 'plain'} is a file, not a folder; give a path in a folder"


# -- 5. random mutations of the metadata -----------------------------------------------------------------------


MUTATED = ("meta/info.json", "meta/stats.json", "meta/pvae.json", "meta/tasks.parquet",
           "meta/episodes/chunk-000/file-000.parquet")
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-1000, 10**6) | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=6), children, max_size=3),
    max_leaves=5)


@pytest.fixture(scope="module")
def tiny_lerobot(tmp_path_factory) -> Path:
    """Two episodes (push left, push right) in two data files: validated in a tenth of a second."""
    raw = tmp_path_factory.mktemp("tiny") / "raw"
    simulate_dataset("tiny", small_dataset_config(verbs=["push"]), SimulateConfig(), raw)
    out = raw.parent / "lerobot"
    convert_dataset(raw, out, ConvertConfig(data_file_size_mb=0.1))  # one episode a file
    assert len(data_files(out)) == 2 and validate_dataset(out) == []
    return out


def _json_type(value) -> type:
    return type(value)


def _other_value(data, value):
    """Another JSON value of the same type as ``value`` (a nested one changed somewhere inside)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + data.draw(st.sampled_from([-1, 1])) * data.draw(st.integers(1, 1000))
    if isinstance(value, float):
        return data.draw(st.floats(allow_nan=False, allow_infinity=False).filter(lambda f: f != value))
    if isinstance(value, str):
        return data.draw(st.text(max_size=12).filter(lambda s: s != value))
    if isinstance(value, list) and value:
        i = data.draw(st.integers(0, len(value) - 1))
        return [*value[:i], _other_value(data, value[i]), *value[i + 1:]]
    if isinstance(value, dict) and value:
        key = data.draw(st.sampled_from(sorted(value)))
        return {**value, key: _other_value(data, value[key])}
    return data.draw(JSON_VALUES.filter(lambda v: v != value or type(v) is not type(value)))


def _nodes(node, prefix=()):
    """The path (keys and indices) of every value inside ``node``."""
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield (*prefix, key)
        yield from _nodes(child, (*prefix, key))


def _replace(node, path, value):
    """``node`` with the value at ``path`` replaced by ``value`` (``_DELETE``: deleted)."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    out = dict(node) if isinstance(node, dict) else list(node)
    if value is _DELETE and not rest:
        del out[head]
    else:
        out[head] = _replace(node[head], rest, value)
    return out


_DELETE = object()


def _get(node, path):
    for key in path:
        node = node[key]
    return node


def _mutate_json(data, path: Path) -> str:
    """One random change of a JSON file, rewritten as the writer writes it; returns what it did."""
    value = json.loads(path.read_text())
    kind = data.draw(st.sampled_from(["value", "type", "delete", "add", "replace", "reorder", "reformat"]))
    nodes = list(_nodes(value))
    objects = [()] * isinstance(value, dict) + [p for p in nodes if isinstance(_get(value, p), dict)]
    text = None
    if kind == "value" and nodes:
        where = data.draw(st.sampled_from(nodes))
        value = _replace(value, where, _other_value(data, _get(value, where)))
    elif kind == "type" and nodes:
        where = data.draw(st.sampled_from(nodes))
        old = _get(value, where)
        value = _replace(value, where, data.draw(JSON_VALUES.filter(lambda v: _json_type(v) is not _json_type(old))))
    elif kind == "delete" and nodes:
        where = data.draw(st.sampled_from(nodes))
        value = _replace(value, where, _DELETE)
    elif kind == "add" and objects:
        where = data.draw(st.sampled_from(objects))
        node = _get(value, where)
        key = data.draw(st.text(max_size=10).filter(lambda k: k not in node))
        value = _replace(value, where, {**node, key: data.draw(JSON_VALUES)})
    elif kind == "replace":
        value = data.draw(JSON_VALUES)
    elif kind == "reorder" and objects:
        where = data.draw(st.sampled_from(objects))
        node = _get(value, where)
        value = _replace(value, where, dict(reversed(list(node.items()))))
    else:  # the same values in another layout
        kind, text = "reformat", json.dumps(value, indent=data.draw(st.sampled_from([None, 1, 2])))
    path.write_text(text if text is not None else json.dumps(value, indent=4) + "\n")
    return kind


def _mutate_parquet(data, path: Path) -> str:
    """One random change of a Parquet file: a cell's value, a column's type, a column dropped or added."""
    table = pq.read_table(path)
    kind = data.draw(st.sampled_from(["value", "type", "delete", "add"]))
    name = data.draw(st.sampled_from(table.column_names))
    index = table.column_names.index(name)
    values = table[name].to_pylist()
    if kind == "value" and values:
        row = data.draw(st.integers(0, len(values) - 1))
        values[row] = _other_value(data, values[row])
        try:
            table = table.set_column(index, table.schema.field(index), pa.array(values, table.schema.field(index).type))
        except (pa.ArrowException, OverflowError, TypeError, ValueError):  # no value of that type: another type
            kind = "type"
    if kind == "type":
        table = table.set_column(index, name, pa.array([json.dumps(v) for v in values], pa.string()))
    elif kind == "delete":
        table = table.drop_columns([name])
    elif kind == "add":
        table = table.append_column(f"{name}.extra", pa.array(range(table.num_rows), pa.int64()))
    pq.write_table(table, path)
    return kind


def _flip_bit(data, root: Path) -> str:
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    path = root / data.draw(st.sampled_from(files))
    content = bytearray(path.read_bytes())
    content[data.draw(st.integers(0, len(content) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    path.write_bytes(bytes(content))
    return f"flip {path.relative_to(root)}"


def _record(content: bytes):
    """What a reader reads of meta/pvae.json: its values, whatever the layout and key order (None: unreadable)."""
    try:
        return json.dumps(json.loads(content.decode()), sort_keys=True)
    except ValueError:
        return None


def _read_all(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_random_metadata_mutations_are_reported_exactly_when_they_change_what_is_read(tiny_lerobot, tmp_path):
    """A change of a checksummed file is always caught; a change of meta/pvae.json's values by its schema, the
    provenance or its record digest; a no-op (keys reordered, another layout) is not reported."""
    before = _read_all(tiny_lerobot)
    counts: Counter = Counter()

    # derandomize: the same mutations on every run and machine, so a failure is reproduced by rerunning
    @settings(max_examples=200, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(data=st.data())
    def mutate_and_validate(data):
        with tempfile.TemporaryDirectory(dir=tmp_path) as folder:
            root = Path(folder) / "dataset"
            shutil.copytree(tiny_lerobot, root)
            if data.draw(st.integers(0, 4)) == 0:
                what = _flip_bit(data, root)
            else:
                name = data.draw(st.sampled_from(MUTATED))
                mutate = _mutate_json if name.endswith(".json") else _mutate_parquet
                what = f"{mutate(data, root / name)} {name}"
            after = _read_all(root)
            changed = any(after[name] != content for name, content in before.items()
                          if name != "meta/pvae.json") or \
                _record(after["meta/pvae.json"]) != _record(before["meta/pvae.json"])
            with warnings.catch_warnings(record=True) as warned:
                warnings.simplefilter("always")
                problems = validate_dataset(root)  # raises nothing
            assert not [w for w in warned if issubclass(w.category, RuntimeWarning)], (what, warned)  # numpy's
            counts["tried"] += 1
            counts["changed"] += changed
            counts["found"] += bool(problems)
            counts["found and changed"] += bool(problems) and changed
            assert bool(problems) == changed, (what, problems)
            assert all("\n" not in p and "Traceback" not in p for p in problems), problems

    mutate_and_validate()
    print(f"\nmutations tried {counts['tried']}: {counts['changed']} changed what a reader reads, "
          f"{counts['found']} reported ({counts['found and changed']} of the changed)")
    assert counts["found"] == counts["changed"] == counts["found and changed"] and counts["tried"] >= 50
