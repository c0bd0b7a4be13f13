"""dvc.yaml writes the paths that pipeline/paths.py builds: every output it declares is one of its templates
(a file inside a template's folder, or a template's sidecar with another suffix)."""

from __future__ import annotations

import re
from fnmatch import fnmatch
from pathlib import Path

import pytest
import yaml

from pipeline import paths

REPO = Path(__file__).resolve().parents[1]
TEMPLATES = {  # each template under its top folder (paths.DATA, paths.MODELS, paths.REPORTS)
    "data": [paths.RAW, paths.DATASET, paths.FEATURES, paths.PUBLISH],
    "models": [paths.CAE_WEIGHTS, paths.EXPERIMENT_MODELS, paths.RUN_WEIGHTS],
    "reports": [paths.CAE_REPORTS, paths.TRAIN_CURVES, paths.METRICS, paths.LATENTS, paths.EXECUTION, paths.UNDERSTANDING, paths.RESULTS, paths.EXECUTION_RESULTS, paths.TIMINGS,
                paths.REPORT, paths.SCENES_REPORT, paths.FIGURES],
}


def _pattern(path: str) -> str:
    """A path with its fields (``${key}`` in dvc.yaml, ``{name}`` in a template) as ``*``."""
    return re.sub(r"\$?\{[^}]+\}", "*", path)


def _declared(pipeline: str = "dvc.yaml") -> list[str]:
    stages = yaml.safe_load((REPO / pipeline).read_text())["stages"]
    found = []
    for stage in stages.values():
        body = stage.get("do", stage)
        for kind in ("outs", "metrics", "plots"):
            for entry in body.get(kind, []):
                found.append(next(iter(entry)) if isinstance(entry, dict) else entry)
    return found


def _known(path: str) -> bool:
    top, _, rest = _pattern(path).partition("/")
    for template in map(_pattern, TEMPLATES.get(top, [])):
        stem, suffix = template.rsplit(".", 1) if "." in template.rsplit("/", 1)[-1] else (template, "")
        if fnmatch(rest, template) or rest.startswith(template + "/") or (suffix and rest.startswith(stem + ".")):
            return True
    return False


def test_every_output_dvc_declares_is_a_template_of_pipeline_paths():
    declared = _declared()
    assert len(declared) > 15
    assert [path for path in declared if not _known(path)] == []


@pytest.mark.parametrize("pipeline", ["corpus/dvc.yaml", "scenes/dvc.yaml"])
def test_the_side_pipelines_write_the_same_layout_in_their_own_folders(pipeline):
    """corpus/dvc.yaml runs in corpus/, scenes/dvc.yaml in scenes/: their outputs are the templates below."""
    declared = _declared(pipeline)
    assert len(declared) > 5
    assert [path for path in declared if not _known(path)] == []


def test_the_templates_build_the_paths_the_stages_use():
    assert paths.dataset("colours") == Path("data/lerobot/colours")
    assert paths.run_weights("exp1b", "pvae-cs", 2, Path("m")) == Path("m/exp1b/pvae-cs/fold-2.safetensors")
    assert paths.timing("train-exp2") == Path("reports/timings/train-exp2.json")
