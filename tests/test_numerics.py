"""Portable numerics: the same bytes whatever the ISA the libraries could use, the cores, the compiler, the Python.

Each case trains a regular CAE, extracts its features, and trains a PVAE + PRAE ensemble and PVAE-BERT,
small (tests/numerics_probe.py), in a fresh process, and compares the digests of what they wrote. Under
portable numerics every case must give the same bytes; under native numerics the same cases give other
bytes (what each test shows beside it, so that none of them can pass because the probe sees nothing).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import numerics
from pipeline.cli import app
from pipeline.config import ConfigError
from pipeline.threads import available_cores
from tests.learn.common import make_params

REPO = Path(__file__).resolve().parents[1]
PY312 = REPO / ".venv-py312" / "bin" / "python"  # Python 3.12 with the same torch (make py312-setup)
# The probe's portable digests per torch release, as first measured (on an AMD EPYC, AVX-512, 2 cores):
# another machine that runs this file compares its own bytes with them.
COMMITTED = REPO / "tests" / "numerics_digests.json"

# Settings a machine (or its user) may have: a newer vector unit than AVX2 for each library, an older one,
# and glibc's own routines without AVX-512. Portable numerics override the first two kinds and do not
# depend on the third.
WIDER = {"ATEN_CPU_CAPABILITY": "avx512", "ONEDNN_MAX_CPU_ISA": "AVX512_CORE_AMX", "MKL_CBWR": "AUTO"}
OLDER = {"ATEN_CPU_CAPABILITY": "default", "ONEDNN_MAX_CPU_ISA": "AVX", "MKL_CBWR": "COMPATIBLE"}
NO_AVX512_GLIBC = {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX512F,-AVX512DQ,-AVX512BW,-AVX512VL,-AVX512CD"}


def probe(dataset: Path, work: Path, mode: str, env: dict[str, str] | None = None,
          prefix: list[str] | None = None, python: str = sys.executable) -> dict[str, str]:
    """The digests of tests/numerics_probe.py run with ``mode`` in a fresh process (``prefix``: e.g. taskset)."""
    clean = {k: v for k, v in os.environ.items() if k not in numerics.PORTABLE_ENV}  # the shell of a new machine
    out = work / f"run{len(list(work.glob('run*')))}"
    done = subprocess.run([*(prefix or []), python, "-m", "tests.numerics_probe", str(dataset), str(out)],
                          env={**clean, "PVAE_NUMERICS": mode, **(env or {})}, cwd=REPO, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["numerics"] == mode
    return {k: found[k] for k in ("cae", "features", "pvae", "pvae-bert")}


# --- what portable refuses, in one line ---

def test_a_machine_without_avx2_is_refused_in_one_line_naming_what_it_lacks():
    flags = set(numerics.X86_64_V3) - {"avx2", "fma"}
    with pytest.raises(numerics.NumericsError, match=r"x86-64-v3 CPU \(AVX2, FMA\); this one lacks avx2, fma: "
                                                     r"set numerics: native"):
        numerics.check_cpu("x86_64", flags)
    with pytest.raises(numerics.NumericsError, match="defined for x86-64 CPUs; this machine is aarch64"):
        numerics.check_cpu("aarch64", set())
    numerics.check_cpu("x86_64", set(numerics.X86_64_V3))  # every flag there: no error


def test_pvae_refuses_portable_numerics_on_a_cpu_without_avx2_before_anything_runs(monkeypatch, tmp_path):
    monkeypatch.setattr(numerics, "cpu_flags", lambda: {"sse2", "avx"})
    params = tmp_path / "params.yaml"
    params.write_text("numerics: portable\n")
    result = CliRunner().invoke(app, ["cae", "train", "colours", "--params", str(params)])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "error: numerics: portable needs an x86-64-v3 CPU (AVX2, FMA); this one lacks avx2, bmi1, bmi2, f16c, fma, "
        "abm, movbe, xsave: set numerics: native (its bytes are this machine's own)"]


def test_portable_is_refused_once_torch_was_loaded_without_it(monkeypatch):
    import torch  # noqa: F401 - loaded, as in any process that imported torch first

    assert numerics.apply("portable") == "portable"  # this test process set it up before torch (conftest)
    monkeypatch.delenv("MKL_CBWR")
    assert numerics.in_force() == "native"
    with pytest.raises(numerics.NumericsError, match="before torch is imported"):
        numerics.apply("portable")


def test_portable_params_refuse_one_thread_per_core():
    with pytest.raises(ConfigError, match=r"cae.threads: 0 \(one per core\) makes the bytes depend on the machine"):
        make_params({"cae.threads": 0})
    with pytest.raises(ConfigError, match=r"train.threads: 0"):
        make_params({"train.threads": 0})
    assert make_params({"numerics": "native", "train.threads": 0}).train.threads == 0


def test_each_numerics_and_compiler_builds_its_own_kernel_with_its_own_flags(monkeypatch):
    from pipeline.nets.fused import module_name

    assert "-ffast-math" not in numerics.kernel_flags("portable") and "-march=x86-64-v3" in numerics.kernel_flags(
        "portable") and "-ffp-contract=off" in numerics.kernel_flags("portable")
    assert "-march=native" in numerics.kernel_flags("native")
    monkeypatch.setenv("CXX", "/usr/bin/clang++")
    assert module_name() == "pvae_fused_cell_portable_clang_"
    monkeypatch.delenv("MKL_DYNAMIC")
    assert module_name() == "pvae_fused_cell_native_clang_"


# --- the same bytes (slow: each case is a fresh process that trains four models) ---

@pytest.fixture(scope="module")
def portable(small_lerobot, tmp_path_factory) -> tuple[Path, Path, dict[str, str]]:
    work = tmp_path_factory.mktemp("numerics")
    return small_lerobot, work, probe(small_lerobot, work, "portable")


@pytest.mark.slow
def test_portable_bytes_are_the_committed_ones(portable):
    import torch

    release = torch.__version__.split("+")[0]
    committed = json.loads(COMMITTED.read_text())
    assert release in committed, f"{COMMITTED.name} holds no digests for torch {release} (a new torch may " \
                                 f"change the bytes): these are its own, {portable[2]}"
    assert portable[2] == committed[release]


@pytest.mark.slow
def test_portable_bytes_do_not_depend_on_the_vector_unit_the_libraries_may_use(portable):
    dataset, work, base = portable
    for env in (WIDER, OLDER, NO_AVX512_GLIBC):
        assert probe(dataset, work, "portable", env) == base, env
    # native: each library runs what it is let, and the bytes follow
    native = probe(dataset, work, "native")
    older = probe(dataset, work, "native", OLDER)
    assert native != base and older != native and older != base
    assert native["cae"] != older["cae"] and native["pvae-bert"] != older["pvae-bert"]


@pytest.mark.slow
def test_portable_bytes_do_not_depend_on_the_cores_available(portable):
    dataset, work, base = portable
    assert available_cores() >= 2, "this test compares one core with two"
    assert probe(dataset, work, "portable", prefix=["taskset", "-c", "0"]) == base
    assert probe(dataset, work, "portable", prefix=["taskset", "-c", "0,1"]) == base
    # native: one thread per available core, so one core trains other bytes than two
    one, two = (probe(dataset, work, "native", prefix=["taskset", "-c", cores]) for cores in ("0", "0,1"))
    assert one["cae"] != two["cae"] and one["features"] != two["features"]


@pytest.mark.slow
def test_portable_bytes_do_not_depend_on_the_compiler_of_the_fused_kernels(portable):
    dataset, work, base = portable
    compilers = [c for c in ("g++", "clang++") if shutil.which(c)]
    assert compilers == ["g++", "clang++"], "needs g++ and clang++ (with libomp): make compilers"
    for compiler in compilers:
        assert probe(dataset, work, "portable", {"CXX": compiler}) == base, compiler


@pytest.mark.slow
def test_portable_bytes_do_not_depend_on_the_python_version(portable):
    import torch

    dataset, work, base = portable
    assert PY312.exists(), f"needs {PY312}, Python 3.12 with the same torch: make py312-setup"
    version = subprocess.run([str(PY312), "-c", "import sys, torch; print(sys.version_info[:2], torch.__version__)"],
                             capture_output=True, text=True, check=True).stdout.split()
    # the same release (PyPI's 3.12 build carries CUDA libraries beside the CPU kernels: "+cu130")
    assert version[:2] == ["(3,", "12)"] and version[2].split("+")[0] == torch.__version__.split("+")[0]
    assert sys.version_info[:2] != (3, 12)
    assert probe(dataset, work, "portable", python=str(PY312)) == base


def test_bfloat16_products_need_native_numerics():
    with pytest.raises(ConfigError, match="train.matmul_precision: bfloat16 .* holds at AVX2; set numerics: native"):
        make_params({"train.matmul_precision": "bfloat16"})
    assert make_params({"numerics": "native", "train.matmul_precision": "bfloat16"}).train.matmul_precision == "bfloat16"


def test_a_selection_model_of_other_numerics_is_not_this_one():
    from pipeline.learn.select import training_key

    native = make_params({"numerics": "native"})
    assert training_key(make_params(), "learn", "pvae") == training_key(native, "learn", "pvae") + "-portable"


def test_a_ray_task_must_hold_a_thread_count_some_node_has():
    from types import SimpleNamespace

    from pipeline.engines import EngineError, _check_cpus, task_cpus

    with pytest.raises(EngineError, match=r"train.threads: 0 \(one per core\) cannot be reserved on a Ray node"):
        task_cpus(0, "train.threads")
    assert task_cpus(2, "train.threads") == 2
    cluster = SimpleNamespace(nodes=lambda: [{"Alive": True, "Resources": {"CPU": 1.0}},
                                             {"Alive": False, "Resources": {"CPU": 8.0}}])
    with pytest.raises(EngineError, match="each task needs 2 CPUs .* no node of the Ray cluster at 'h:1' has more "
                                          "than 1"):
        _check_cpus(cluster, 2, "h:1")
    _check_cpus(cluster, 1, "h:1")
