import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from momba.config import Config
from momba.provenance import cpu_info, git_commit, library_versions, pinned_closure, provenance
from momba.training.run_folder import RunFolder

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse4_2 avx avx2 fma f16c bmi2
processor\t: 1
model name\t: AMD EPYC 7B13
flags\t\t: fpu sse4_2 avx avx2 fma f16c bmi2
"""


def test_cpu_info_reads_model_and_the_features_that_change_kernels(tmp_path):
    path = tmp_path / "cpuinfo"
    path.write_text(CPUINFO)
    info = cpu_info(path)
    assert info["model"] == "AMD EPYC 7B13"
    # only the listed instruction-set features, in CPU_FEATURES order; bmi2/fpu are not kept
    assert info["features"] == ["sse4_2", "avx", "avx2", "fma", "f16c"]
    assert info["cores"] >= 1


def test_library_versions_are_the_installed_ones():
    import jax
    import mujoco

    versions = library_versions()
    assert versions["jax"] == jax.__version__
    assert versions["mujoco"] == mujoco.__version__
    assert "not-a-library" not in versions


def test_git_commit_is_this_checkout_head():
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    info = git_commit(root)
    assert info is not None and info["commit"] == head
    assert isinstance(info["dirty"], bool)
    assert git_commit("/") is None  # outside any checkout: no commit


def test_a_new_run_folder_records_its_provenance_and_still_reads_as_the_same_run(tmp_path):
    config = Config(env_id="momba/Hopper-v4", steps=1000)
    folder = RunFolder(tmp_path / "run")
    folder.create(config.to_dict(), "0.1.0")
    record = json.loads(folder.config_path.read_text())
    assert record["provenance"] == json.loads(json.dumps(provenance()))
    assert record["provenance"]["libraries"]["numpy"] == np.__version__
    assert folder.read_config() == config.to_dict()


def test_pinned_closure_is_the_dependency_closure_at_installed_versions():
    import importlib.metadata

    import jax

    pins = pinned_closure("momba", ("dev",))
    assert f"jax=={jax.__version__}" in pins
    assert any(p.startswith("pytest==") for p in pins)  # the dev extra is followed
    assert not any(p.lower().startswith("momba==") for p in pins)
    small = pinned_closure("moocore")
    assert not any(p.startswith("jax==") for p in small)  # only what moocore needs
    for pin in pins:
        name, version = pin.split("==")
        assert importlib.metadata.version(name) == version


def test_describe_machine_names_the_cpu_and_versions(tmp_path):
    import jax

    from momba.provenance import describe_machine

    line = describe_machine()
    assert line.startswith(f"cpu {cpu_info()['model']} ({cpu_info()['cores']} cores; ")
    assert f"jax {jax.__version__}" in line and "\n" not in line


def test_pinned_closure_pins_the_distribution_that_imports(tmp_path, monkeypatch):
    # setuptools puts its _vendor folder (with its own packaging-*.dist-info) on sys.path;
    # the pin must be the version `import packaging` gets: the first on sys.path
    import sys

    import packaging

    vendored = tmp_path / "vendor" / "packaging-99.0.dist-info"
    vendored.mkdir(parents=True)
    (vendored / "METADATA").write_text("Metadata-Version: 2.1\nName: packaging\nVersion: 99.0\n")
    monkeypatch.setattr(sys, "path", [*sys.path, str(tmp_path / "vendor")])
    assert f"packaging=={packaging.__version__}" in pinned_closure("momba", ("dev",))
