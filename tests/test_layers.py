"""The package's layers import downward only (docs/architecture.md), and the learning stages never load the
simulator."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"
LAYERS = {"formats": 1, "sim": 2, "vision": 3, "nets": 3, "learn": 4, "report": 5, "viz": 5}
COMMANDS = 6  # the command line: pipeline.cli, pipeline.__main__ and every package's cli module


def _module(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _unit(module: str) -> tuple[int, str]:
    """(layer, unit): the layer a module belongs to, and the package (or shared module) it is part of."""
    parts = module.split(".")
    if module in ("pipeline.cli", "pipeline.__main__") or (len(parts) == 3 and parts[2] == "cli"):
        return COMMANDS, module
    if len(parts) > 1 and parts[1] in LAYERS:
        return LAYERS[parts[1]], parts[1]
    return 0, module  # shared: config, schema, language, files, ...


def _imports(path: Path) -> list[str]:
    """Every pipeline module ``path`` imports, at its top or inside a function."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pipeline."):
            found.append(node.module)
        elif isinstance(node, ast.Import):
            found.extend(a.name for a in node.names if a.name.startswith("pipeline."))
    return found


def test_imports_run_downward_only():
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module(path)
        layer, unit = _unit(module)
        for target in _imports(path):
            target_layer, target_unit = _unit(target)
            upward = target_layer > layer
            sideways = target_layer == layer and target_unit != unit and layer not in (0, COMMANDS)
            if upward or sideways:
                wrong.append(f"{module} (layer {layer}) imports {target} (layer {target_layer})")
    assert wrong == []


@pytest.mark.parametrize("module", ["pipeline.learn.train", "pipeline.learn.evaluate", "pipeline.vision.train",
                                    "pipeline.vision.extract", "pipeline.formats.convert", "pipeline.report.build",
                                    "pipeline.cli"])
def test_the_stages_that_need_no_simulator_do_not_load_pybullet(module):
    code = f"import sys, {module}; print('pybullet' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"
