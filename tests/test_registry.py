"""The registry of verbs, colours and shapes: declared in a params file alone, then recorded, converted, trained,
evaluated and executed (docs/simulation.md, "New verbs and objects", run as written); and its refusals."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline import registry
from pipeline.config import ConfigError, SimulateConfig, fingerprint, parse_params
from pipeline.schema import ActionSpec

REPO = Path(__file__).resolve().parents[1]
PVAE = Path(sys.executable).with_name("pvae")
TAP = {"synonym": "prod", "direction": "away", "travel": 0.03, "profile": "constant"}


@pytest.fixture(autouse=True)
def _own_registry():
    with registry.scoped():
        yield


def _documented_commands() -> str:
    section = (REPO / "docs" / "simulation.md").read_text().split("## New verbs and objects", 1)[1].split("\n## ")[0]
    (block,) = re.findall(r"```bash\n(.*?)```", section, flags=re.S)
    return block


@pytest.mark.slow
def test_a_verb_and_a_urdf_shape_from_params_alone_go_through_every_stage(tmp_path):
    env = {**os.environ, "PATH": f"{PVAE.parent}{os.pathsep}{os.environ['PATH']}", "PYTHONPATH": str(REPO)}
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", _documented_commands()], cwd=tmp_path, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    project = tmp_path / "toys"
    manifest = json.loads((project / "data" / "raw" / "toys" / "manifest.json").read_text())
    assert {"tap", "prod", "teacup", "beaker"} <= set(manifest["vocabulary"])
    assert set(manifest["declared"]) == {"verbs", "shapes"} and manifest["declared"]["shapes"]["teacup"]["files"]
    by_verb = {verb: [e["target_displacement"] for e in manifest["episodes"] if e["action"].startswith(verb)]
               for verb in ("PUSH", "TAP")}
    assert len(by_verb["TAP"]) == len(by_verb["PUSH"]) == 24
    assert np.mean(by_verb["TAP"]) < np.mean(by_verb["PUSH"]) - 0.01  # its 3 cm stroke against push's 5 cm
    tasks = set(pq.read_table(project / "data" / "lerobot" / "toys" / "meta" / "tasks.parquet").to_pandas().index)
    assert {"tap red teacup fast", "push yellow teacup fast", "tap yellow duck fast"} <= tasks  # colour and shape
    sidecar = json.loads((project / "models" / "toys" / "pvae-cs" / "fold-0.json").read_text())
    assert sidecar["model"]["words"] == 6  # BOS, verb, colour, shape, speed, EOS
    results = json.loads((project / "reports" / "results" / "toys.json").read_text())
    assert "pvae-cs" in results
    execution = json.loads((project / "reports" / "execution" / "toys.json").read_text())
    assert execution["recorded"]["success"] == 1.0  # every recorded tap and push, replayed, passes its check
    assert (project / "toys.rrd").stat().st_size > 10_000  # the viewer, which loads no params, read the dataset's words
    info = json.loads((project / "data" / "lerobot" / "toys" / "meta" / "pvae.json").read_text())
    assert info["declared"] == manifest["declared"]


TEAL = {"teal": {"synonym": "turquoise", "rgb": [0.0, 0.5, 0.5]}}


def _params(group: tuple[str, ...] = ("red", "green"), **tables) -> dict:
    return {**tables, "datasets": {"mine": {"named_by": "colour", "groups": [list(group)], "verbs": ["tap"]}}}


def _refused(raw: dict) -> str:
    with pytest.raises(ConfigError) as err:
        parse_params(raw)
    assert "\n" not in str(err.value)
    return str(err.value)


def test_a_declared_verb_and_colour_make_a_dataset_of_them():
    params = parse_params(_params(("red", "teal"), verbs={"tap": TAP}, colours=TEAL))
    assert params.datasets["mine"].verbs == ["tap"] and "teal" in registry.COLOUR_SPECS
    assert registry.declared()["verbs"] == {"tap": TAP}


@pytest.mark.parametrize(("tables", "message"), [
    ({"verbs": {"push": {"synonym": "shove", "direction": "away"}}}, "verbs.push: a built-in verb"),
    ({"verbs": {"tap": {**TAP, "synonym": "scarlet"}}}, "verbs.tap: 'scarlet' is already a word of colours.red"),
    ({"verbs": {"tap": {**TAP, "direction": "up"}}}, "verbs.tap.direction: Input should be"),
    ({"verbs": {"Nudge": TAP}}, "verbs.Nudge: a word is one lower-case token"),
    ({"verbs": {"tap": {**TAP, "synonym": "tap"}}}, "verbs.tap.synonym: must differ"),
    ({"shapes": {"toy": {"synonym": "plaything", "urdf": "no/such.urdf"}}}, "shapes.toy: urdf: no such file"),
    ({"shapes": {"toy": {"synonym": "plaything"}}}, "shapes.toy: a shape needs either a urdf file"),
    ({"colours": {"teal": {"synonym": "turquoise", "rgb": [0.0, 2.0, 0.5]}}}, "colours.teal.rgb: each of red"),
])
def test_a_declaration_that_cannot_be_added_is_one_line_naming_its_key(tables, message):
    assert message in _refused(_params(**tables))


def test_a_dataset_of_an_undeclared_verb_is_refused_naming_the_section_to_declare_it_in():
    assert "unknown verb 'tap'" in _refused(_params()) and "verbs section" in _refused(_params())


def test_the_same_declaration_twice_is_kept_and_another_one_refused():
    parse_params(_params(verbs={"tap": TAP}))
    parse_params(_params(verbs={"tap": TAP}))  # a second load of the same file
    assert "already a declared verb" in _refused(_params(verbs={"tap": {**TAP, "travel": 0.04}}))


def test_a_recordings_hash_covers_the_declared_motion_and_leaves_built_in_datasets_as_they_were():
    from pipeline.sim.dataset import dataset_hash

    sim = SimulateConfig()
    study = parse_params({"datasets": {"c": {"groups": [["red", "green"]]}}}).datasets["c"]
    assert dataset_hash(sim, study) == fingerprint(sim, study)
    mine = parse_params(_params(("red", "teal"), verbs={"tap": TAP}, colours=TEAL))
    hashes = {dataset_hash(sim, mine.datasets["mine"])}
    with registry.scoped():
        registry.VERB_SPECS["tap"] = registry.VERB_SPECS["tap"].model_copy(update={"travel": 0.04})
        hashes.add(dataset_hash(sim, mine.datasets["mine"]))
    assert len(hashes) == 2 and fingerprint(sim, mine.datasets["mine"]) not in hashes


@pytest.mark.parametrize(("direction", "side", "expected"), [
    ("away", "left", (1, 0)), ("towards", "right", (-1, 0)), ("outwards", "left", (0, 1)),
    ("outwards", "right", (0, -1)), ("inwards", "left", (0, -1)), ("inwards", "middle", (0, -1)),
    ("left", "right", (0, 1)), ("right", "left", (0, -1)),
])
def test_a_declared_verb_moves_its_target_in_its_direction(direction, side, expected):
    registry.declare(verbs={"shift": {"synonym": "budge", "direction": direction}})
    assert tuple(ActionSpec("shift", side, "slow").direction) == expected


def test_a_constant_profile_strokes_at_one_speed_and_min_jerk_does_not():
    from pipeline.config import TrajectoryConfig
    from pipeline.sim.actions import Stroke, fingertip_path

    config = TrajectoryConfig()
    stroke = Stroke(hover=np.array([0.2, 0.0, 0.45]), start=np.array([0.2, 0.0, 0.37]), end=np.array([0.26, 0, 0.37]))
    steps = {}
    for profile in ("constant", "min_jerk"):
        path = fingertip_path(stroke, np.array([0.1, 0.1, 0.5]), 100, config, profile)
        stroking = path[51:89, 0]  # inside the stroke: from 50 % to 90 % of the episode
        steps[profile] = np.diff(stroking)
    assert np.ptp(steps["constant"]) < 1e-9 < np.ptp(steps["min_jerk"])


def _verbs_here() -> list[str]:
    return list(registry.VERB_SPECS)


def test_spawned_workers_know_the_declared_verbs():
    from pipeline.engines import run_tasks

    registry.declare(verbs={"tap": TAP})
    (verbs,) = run_tasks(_verbs_here, [()], workers=1)
    assert verbs == ["push", "pull", "slide", "tap"]


def test_a_refused_declaration_adds_nothing():
    with pytest.raises(registry.RegistryError):
        registry.declare(verbs={"tap": TAP}, colours={"teal": {"synonym": "scarlet", "rgb": [0.0, 0.5, 0.5]}})
    assert "tap" not in registry.VERB_SPECS and "prod" not in registry.SYNONYMS["verbs"].values()


def test_entries_are_as_strict_as_the_params():
    assert "travel" in _refused(_params(verbs={"tap": {**TAP, "travel": "0.03"}}))


def test_a_urdf_of_many_links_or_missing_meshes_is_refused_naming_the_file(tmp_path):
    import pybullet_data

    assert "has 16 links" in _refused({"shapes": {"robot": {"synonym": "droid", "urdf": "pybullet_data/r2d2.urdf"}}})
    urdf = tmp_path / "toy.urdf"
    urdf.write_text(Path(pybullet_data.getDataPath(), "objects", "mug.urdf").read_text())  # its meshes stay behind
    assert f"{urdf} names 'mug.obj', which is not there" in _refused(
        {"shapes": {"toy": {"synonym": "plaything", "urdf": str(urdf)}}})
    urdf.write_text("<robot><link>")
    assert "not a readable URDF" in _refused({"shapes": {"toy": {"synonym": "plaything", "urdf": str(urdf)}}})


def test_a_recording_declared_otherwise_is_refused_and_one_declared_alike_is_read():
    recorded = {"verbs": {"tap": {**TAP, "files": "ignored"}}}
    registry.declare_recorded(recorded, "raw/manifest.json")  # as a viewer that loaded no params
    assert registry.VERB_SPECS["tap"].travel == 0.03
    with registry.scoped():
        registry.VERB_SPECS["tap"] = registry.VERB_SPECS["tap"].model_copy(update={"travel": 0.04})
        with pytest.raises(registry.RegistryError, match="raw/manifest.json: recorded with other verbs"):
            registry.declare_recorded(recorded, "raw/manifest.json")


TEACUP = {"synonym": "beaker", "urdf": "pybullet_data/objects/mug.urdf", "scale": 0.35}


@pytest.mark.parametrize("yaw", [0.0, 0.9, -2.0])
def test_a_urdf_objects_pose_is_its_box_centre_where_it_stands(yaw):
    from pipeline.sim.bullet import pybullet as p
    from pipeline.sim.objects import ObjectSpec, spawn
    from pipeline.sim.robot import Robot
    from pipeline.sim.scene import Arrangement, Scene

    registry.declare(shapes={"teacup": TEACUP})
    client = p.connect(p.DIRECT)
    try:
        spec = ObjectSpec("teacup", "teacup", "red", scale=1.1)
        assert spec.centre_offset is not None and max(map(abs, spec.centre_offset)) > 1e-3  # not its mass centre
        body = spawn(client, spec, (0.22, 0.05), yaw, 0.34, mass=0.05, friction=0.5)
        scene = Scene(client, Robot.__new__(Robot), (body,), Arrangement(spec))
        pose = scene.object_poses()[0]
        low, high = p.getAABB(body, physicsClientId=client)
        assert np.allclose(pose[:3], [(lo + h) / 2 for lo, h in zip(low, high, strict=True)], atol=2e-3)
        assert np.allclose(pose[:2], (0.22, 0.05), atol=1e-6) and abs(low[2] - 0.34) < 1e-3
        moved = pose.copy()
        moved[:2] += (0.03, -0.02)
        scene.place_object(0, moved)
        assert np.allclose(scene.object_poses()[0], moved, atol=1e-6)
    finally:
        p.disconnect(client)
