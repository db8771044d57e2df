"""The tests' own layout (docs/testing.md): every test module in one group folder, shared
data and helpers only in tests/helpers/, no test module importing another one, and every
test path the docs and scripts name (scripts/mutation.sh's table among them) existing."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from helpers.paths import REPO

TESTS = REPO / "tests"
GROUPS = ("unit", "robot", "session", "cli", "tui", "repo")


def _test_modules() -> list[Path]:
    return sorted(TESTS.rglob("test_*.py"))


def _imported(path: Path) -> set[str]:
    """Every module name `path` imports, at the top or inside a function."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_no_test_module_is_left_in_tests_itself():
    assert [p.name for p in TESTS.glob("test_*.py")] == []


def test_every_test_module_is_in_a_group_folder():
    misplaced = [str(p.relative_to(TESTS)) for p in _test_modules()
                 if p.parent.parent != TESTS or p.parent.name not in GROUPS]
    assert misplaced == []
    assert {p.parent.name for p in _test_modules()} == set(GROUPS)


def test_test_module_names_are_unique():
    # the folders are not packages: pytest imports each test module by its file name
    names = [p.name for p in _test_modules()]
    assert sorted({n for n in names if names.count(n) > 1}) == []


def test_helpers_hold_no_tests():
    assert [p.name for p in (TESTS / "helpers").rglob("test_*.py")] == []


@pytest.mark.parametrize("path", [p for p in sorted(TESTS.rglob("*.py"))],
                         ids=lambda p: str(p.relative_to(TESTS)))
def test_no_module_imports_a_test_module_or_a_conftest(path: Path):
    test_names = {p.stem for p in _test_modules()}
    bad = sorted(n for n in _imported(path)
                 if n.split(".")[0] in test_names | {"conftest"}
                 or any(part.startswith("test_") for part in n.split(".")))
    assert bad == [], f"{path.relative_to(TESTS)} imports {bad}: move it to tests/helpers/"


def test_the_check_sees_an_import_of_a_test_module(tmp_path: Path):
    # the scan above must catch both forms, at the top and inside a function
    probe = tmp_path / "probe.py"
    probe.write_text("from test_dmp import smooth_demo\n\ndef f():\n    import test_tui\n")
    assert {"test_dmp", "test_tui"} <= _imported(probe)


def _named_test_paths() -> list[tuple[str, str]]:
    """(file, path) for every tests/… .py path the docs, scripts and benchmarks name."""
    sources = [*REPO.glob("docs/*.md"), *REPO.glob("scripts/*"), *REPO.glob("benchmarks/*.py"),
               REPO / "README.md", REPO / ".ci" / "run", REPO / "pyproject.toml"]
    found = []
    for src in sources:
        if src.is_file():
            for m in re.finditer(r"tests/[A-Za-z0-9_/.*]+\.py", src.read_text(errors="replace")):
                found.append((str(src.relative_to(REPO)), m.group(0)))
    return found


def test_every_test_path_the_docs_and_scripts_name_exists():
    # a moved or renamed test file must not leave scripts/mutation.sh or a doc pointing nowhere
    missing = sorted({(src, path) for src, path in _named_test_paths()
                      if not any(REPO.glob(path))})
    assert missing == []
    assert any(src == "scripts/mutation.sh" for src, _ in _named_test_paths())
