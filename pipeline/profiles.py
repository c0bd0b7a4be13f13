"""Profiles: named sets of overrides of ``params.yaml`` (``profiles/<name>.yaml``).

A profile runs the same pipeline at another size. ``pvae profile quick`` prints the
``dvc exp run -S key=value ...`` command that runs it as a DVC experiment (the workspace's
params stay the paper's protocol); ``--write FILE`` writes the merged params instead.
Every override is validated against the params' schema before anything is printed or written.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipeline.config import ConfigError, merged, parse_params, read_yaml

PROFILES = Path("profiles")


def load_profile(name: str, folder: Path = PROFILES) -> dict[str, Any]:
    """The overrides of profile ``name``, as a nested mapping."""
    path = folder / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.yaml"))) or "none"
        raise ConfigError(f"profile {name!r}: no {path} (profiles: {known})")
    overrides = read_yaml(path) or {}
    if not isinstance(overrides, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of params sections")
    return overrides


def apply_profile(params_path: Path, name: str, folder: Path = PROFILES) -> dict[str, Any]:
    """The params of ``params_path`` with profile ``name`` applied, validated.

    A profile changes only keys the params file holds: ``dvc exp run -S key=value`` cannot add one,
    so a profile's command would fail where its merged file did not."""
    raw = read_yaml(params_path) or {}
    overrides = load_profile(name, folder)
    unheld = list(_unheld(raw, overrides))
    if unheld:
        raise ConfigError(f"{folder / (name + '.yaml')}: {unheld[0]}: {params_path} holds no such key, and "
                          f"`dvc exp run -S` can only change keys it holds ({len(unheld)} such key(s))")
    result = merged(raw, overrides)
    parse_params(result, source=f"{params_path} + profile {name}")
    return result


def _unheld(params: dict[str, Any], overrides: dict[str, Any], prefix: str = "") -> Iterator[str]:
    """The dotted keys of ``overrides`` that ``params`` does not hold."""
    for key, value in overrides.items():
        if not isinstance(params, dict) or key not in params:
            yield f"{prefix}{key}"
        elif isinstance(value, dict):
            yield from _unheld(params[key], value, f"{prefix}{key}.")


def flags(overrides: dict[str, Any], prefix: str = "") -> list[str]:
    """``-S key=value`` arguments of ``dvc exp run`` for every leaf of ``overrides``."""
    out = []
    for key, value in overrides.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, dict):
            out += flags(value, f"{dotted}.")
        else:
            out += ["-S", f"{dotted}={_hydra(value)}"]
    return out


def _hydra(value: Any) -> str:
    """A value in the override grammar of ``dvc exp run -S`` (lists as ``[a,b]``, mappings as ``{k:v,...}``)."""
    if isinstance(value, list):
        return "[" + ",".join(_hydra(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ",".join(f"{k}:{_hydra(v)}" for k, v in value.items()) + "}"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)
