"""The package as installed (issue 24 §1): public names, exceptions, bundled data.

The wheel itself is built, installed into a fresh venv and run from another folder by CI
(``.ci/run``, step 3); these are the fast checks of what it relies on.
"""

from __future__ import annotations

import fnmatch
import importlib
import inspect
import os
import pkgutil
import tomllib
import types
from pathlib import Path

import pytest
from typer.testing import CliRunner

import motionspec
from motionspec import bundled, errors
from motionspec.cli import app

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "motionspec"


def test_no_public_function_is_replaced_by_its_module() -> None:
    """Importing a submodule binds its name on the package: no public name may be one."""
    for module in sorted(set(motionspec._API.values())):
        importlib.import_module(module)
    submodules = {m.name for m in pkgutil.iter_modules(motionspec.__path__)}
    for name in motionspec.__all__:
        if name == "__version__":
            continue
        assert name not in submodules, f"motionspec.{name} is also a module"
        obj = getattr(motionspec, name)
        assert callable(obj) and not isinstance(obj, types.ModuleType), name
    assert inspect.isfunction(motionspec.plan) and inspect.isfunction(motionspec.verify)


def _modules() -> list[str]:
    names = ["motionspec"]
    for info in pkgutil.walk_packages(motionspec.__path__, "motionspec."):
        if info.name.endswith("__main__"):
            continue
        names.append(info.name)
    return names


def test_every_exception_lives_in_errors_and_is_exported() -> None:
    found = set()
    for name in _modules():
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if (inspect.isclass(obj) and issubclass(obj, BaseException)
                    and obj.__module__.startswith("motionspec")):
                found.add(obj)
                assert obj.__module__ == "motionspec.errors", f"{obj} is defined in {name}"
    assert {c.__name__ for c in found} <= set(errors.__all__)
    for name in errors.__all__:
        if name != "Origin":
            assert getattr(motionspec, name) is getattr(errors, name), name


def test_package_data_covers_every_bundled_file() -> None:
    """What the wheel ships: every file behind motionspec/data/ matches a package-data
    pattern (the links are followed, as the wheel build does)."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = config["tool"]["setuptools"]["package-data"]["motionspec"]
    files = [(Path(d) / f).relative_to(PACKAGE).as_posix()
             for d, _, names in os.walk(PACKAGE / "data", followlinks=True) for f in names]
    assert {"data/schemas/task.schema.json", "data/tasks/hoap3_kick.yaml",
            "data/robots/hoap3/hoap3.urdf", "data/robots/g1/g1.yaml"} <= set(files)
    for f in files:
        assert any(fnmatch.fnmatch(f, p) and f.count("/") == p.count("/") for p in patterns), f
    # the checkout's folders are the same files
    for folder in ("schemas", "tasks", "robots"):
        assert (PACKAGE / "data" / folder).resolve() == (ROOT / folder).resolve()


def test_schemas_and_tasks_come_from_package_data() -> None:
    from motionspec.spec.schemas import find_schema, load_schema

    assert find_schema("task").parent == bundled.data_dir() / "schemas"
    assert load_schema("result")["type"] == "object"
    tasks = bundled.bundled_tasks()
    assert {"hoap3_kick", "hoap3_step", "g1_kick"} <= set(tasks)


def test_a_bundled_task_by_name_from_another_folder(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert bundled.resolve_task("hoap3_kick") == bundled.bundled_tasks()["hoap3_kick"]
    assert bundled.resolve_task("hoap3_kick.yaml") == bundled.bundled_tasks()["hoap3_kick"]
    assert bundled.resolve_task("sub/hoap3_kick") == "sub/hoap3_kick"  # a path: as given
    run = CliRunner().invoke(app, ["examples"])
    assert run.exit_code == 0 and "hoap3_kick " in run.stdout
    run = CliRunner().invoke(app, ["validate", "hoap3_kick"])
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "ok" in run.stdout
    # a file of that name in the current folder wins over the bundled task
    (tmp_path / "hoap3_kick").write_text("not: [a task", encoding="utf-8")
    run = CliRunner().invoke(app, ["validate", "hoap3_kick"])
    assert run.exit_code == 2


@pytest.mark.parametrize("name", ["no_such_task", "hoap3_kik"])
def test_an_unknown_name_is_a_missing_file(tmp_path, monkeypatch, name) -> None:
    monkeypatch.chdir(tmp_path)
    run = CliRunner().invoke(app, ["validate", name])
    assert run.exit_code == 2 and name in (run.stdout + run.stderr)
