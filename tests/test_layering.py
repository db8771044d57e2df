"""Only `zeno_session/tui` may import Textual: science, I/O and CLI modules stay UI-free.

Two checks: a static scan of every module's import statements (catches a deferred import
inside a function too), and a run-time check that importing every non-tui module in a fresh
interpreter leaves `textual` out of `sys.modules` (catches an indirect import).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "zeno_session"


def _non_tui_modules() -> list[tuple[str, Path]]:
    mods = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[1:2] == ["tui"]:
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if parts[-1] == "__main__":
            continue
        mods.append((".".join(parts), path))
    return mods


def _imported_names(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_no_non_tui_module_mentions_textual_in_an_import() -> None:
    offenders = []
    for mod, path in _non_tui_modules():
        bad = sorted(n for n in _imported_names(path)
                     if n == "textual" or n.startswith("textual."))
        if bad:
            offenders.append(f"{mod}: {', '.join(bad)}")
    assert not offenders, "Textual imported outside zeno_session/tui: " + "; ".join(offenders)


def test_the_scan_sees_a_textual_import(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from textual.app import App\n    return App\n")
    assert "textual.app" in _imported_names(probe)


def test_importing_every_non_tui_module_does_not_load_textual() -> None:
    mods = [m for m, _ in _non_tui_modules()]
    assert "zeno_session.cli.main" in mods and "zeno_session.trajectory" in mods
    code = (
        "import importlib, json, sys\n"
        f"mods = {mods!r}\n"
        "loaded_by, failed = {}, {}\n"
        "for m in mods:\n"
        "    before = 'textual' in sys.modules\n"
        "    try:\n"
        "        importlib.import_module(m)\n"
        "    except Exception as exc:\n"
        "        failed[m] = f'{type(exc).__name__}: {exc}'\n"
        "    if not before and 'textual' in sys.modules:\n"
        "        loaded_by[m] = True\n"
        "print(json.dumps({'textual': 'textual' in sys.modules, 'by': sorted(loaded_by),"
        " 'failed': failed}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    # a module that fails to import was not checked at all: that must not pass silently
    assert not report["failed"], f"modules that did not import: {report['failed']}"
    assert not report["textual"], f"textual was imported by {report['by']}"


def test_cli_help_does_not_load_textual() -> None:
    code = ("import sys\nfrom zeno_session.cli.main import build_parser\nbuild_parser()\n"
            "print('textual' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=True)
    assert proc.stdout.strip() == "False"
