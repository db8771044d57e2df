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

from helpers.paths import REPO

PACKAGE = REPO / "zeno_session"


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


# -- issue 14: typed records across layers, no import cycles, small modules -------------------
#: manifests are read through `session.records` (typed); these modules still read them by
#: key or name a take's files, each with its reason; remove an entry when it is fixed
MANIFEST_READ_EXCEPTIONS = {
    "zeno_session.report.model": "the report reads a folder of its own (reports engineer); "
                                 "to move onto session.records / a TrialSummary",
    "zeno_session.study.robot": "the study reads score.json of many folders by path; to use "
                                "records.ScoreTake",
}
MANIFEST_FILES = {"take.json", "score.json", "trial.json"}


def _manifest_reads(path: Path) -> list[str]:
    """`.manifest` attribute reads and take file names spelled out as a string."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr == "manifest":
            found.append(f"line {node.lineno}: .manifest")
        elif isinstance(node, ast.Constant) and node.value in MANIFEST_FILES:
            found.append(f"line {node.lineno}: {node.value!r}")
    return found


def _all_modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def test_no_manifest_key_is_read_outside_session() -> None:
    offenders = {}
    for mod, path in _all_modules().items():
        if mod.startswith("zeno_session.session"):
            continue
        reads = _manifest_reads(path)
        if reads and mod not in MANIFEST_READ_EXCEPTIONS:
            offenders[mod] = reads
    assert not offenders, f"read a take manifest by key (use session.records): {offenders}"
    stale = [m for m in MANIFEST_READ_EXCEPTIONS if not _manifest_reads(_all_modules()[m])]
    assert not stale, f"no longer read manifests: remove from the exceptions: {stale}"


def test_the_manifest_scan_sees_a_read(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f(take):\n    return take.manifest.get('status'), 'score.json'\n")
    assert len(_manifest_reads(probe)) == 2


def _module_imports(mod: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The package modules `mod` imports anywhere (inside functions too), but not under
    `if TYPE_CHECKING:` (never run); `from pkg import name` counts `pkg.name` if a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for n in node.orelse:
                visit(n)
            return
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            for a in node.names:
                names.add(f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    out = set()
    for n in names:
        while n and n not in mods:
            n = n.rpartition(".")[0]
        if n and n != mod:
            out.add(n)
    return out


def _import_cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[set[str]] = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(comp)
    return out


def test_no_import_cycle_between_modules_counting_imports_inside_functions() -> None:
    mods = _all_modules()
    graph = {m: _module_imports(m, p, mods) for m, p in mods.items()}
    cycles = _import_cycles(graph)
    assert not cycles, f"import cycles: {[sorted(c) for c in cycles]}"


def test_the_cycle_finder_finds_a_cycle_through_a_deferred_import(tmp_path: Path) -> None:
    (tmp_path / "a.py").write_text("import pkg.b\n")
    (tmp_path / "b.py").write_text("def f():\n    from pkg import a\n")
    (tmp_path / "c.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                   "    import pkg.a\n")
    mods = {"pkg.a": tmp_path / "a.py", "pkg.b": tmp_path / "b.py", "pkg.c": tmp_path / "c.py"}
    graph = {m: _module_imports(m, p, mods) for m, p in mods.items()}
    assert graph["pkg.b"] == {"pkg.a"} and graph["pkg.c"] == set()
    assert _import_cycles(graph) == [{"pkg.a", "pkg.b"}]


MAX_LINES = 600
#: modules still over MAX_LINES, each with its reason; remove an entry once it is split
SIZE_EXCEPTIONS: dict[str, str] = {}


def test_no_module_over_600_lines() -> None:
    sizes = {m: len(p.read_text(encoding="utf-8").splitlines())
             for m, p in _all_modules().items()}
    over = {m: n for m, n in sizes.items() if n > MAX_LINES and m not in SIZE_EXCEPTIONS}
    assert not over, f"modules over {MAX_LINES} lines (split them): {over}"
    fixed = [m for m in SIZE_EXCEPTIONS if sizes.get(m, 0) <= MAX_LINES]
    assert not fixed, f"no longer over {MAX_LINES} lines: remove from SIZE_EXCEPTIONS: {fixed}"
