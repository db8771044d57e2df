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
from typing import Any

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
MANIFEST_READ_EXCEPTIONS: dict[str, str] = {}
MANIFEST_FILES = {"take.json", "score.json", "trial.json"}
#: the two modules of session/ that know manifest keys and file names (issue 14)
MANIFEST_OWNERS = {"zeno_session.session.store", "zeno_session.session.records"}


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
        if mod.startswith("zeno_session.session."):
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


def _manifest_keys() -> set[str]:
    """Keys of a take's manifest, score.json and playback.json, from `session.records`
    (step names left out: every layer names the steps)."""
    from dataclasses import fields

    from zeno_session.session import records, store

    keys = {"step", "take"}
    for cls in records.TAKE_TYPES.values():
        keys |= {records._key(f.name) for f in fields(cls) if f.name not in records._BASE}
    for cls in (records.ScoreFile, records.Playback):
        keys |= {f.name for f in fields(cls)}
    return keys - set(store.STEPS)


def _take_file_names() -> set[str]:
    """Every file name `session.store` declares (take data, manifests, session files)."""
    from zeno_session.session import store

    return {v for k, v in vars(store).items() if k.endswith("_FILE") and isinstance(v, str)}


def _keys_used(path: Path, keys: set[str]) -> dict[str, list[int]]:
    """`keys` used as a key (`x["k"]`, `x.get("k")`, `{"k": v}`, `"k" in x`, `k in ("k",)`)
    -> the lines; a docstring or any other text does not count."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: dict[str, list[int]] = {}

    def note(node: ast.AST | None) -> None:
        if isinstance(node, ast.Constant) and node.value in keys:
            found.setdefault(node.value, []).append(node.lineno)

    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript):
            note(node.slice)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in ("get", "setdefault", "pop", "has") and node.args):
            note(node.args[0])
        elif isinstance(node, ast.Dict):
            for k in node.keys:
                note(k)
        elif isinstance(node, ast.Compare) and any(isinstance(o, (ast.In, ast.NotIn))
                                                   for o in node.ops):
            note(node.left)
            for c in node.comparators:
                for e in c.elts if isinstance(c, (ast.Tuple, ast.List, ast.Set)) else ():
                    note(e)
    return found


#: keys of other documents that happen to be spelled as a manifest key, per module of
#: session/ (each with its document); an entry no longer used must be removed
OTHER_DOCUMENT_KEYS = {
    "zeno_session.session.session": (
        {"format_version", "created", "kind", "source"},
        "session.json (created, format_version, the robot's kind and its config's source), "
        "the origin of a trial's params (kind)"),
    "zeno_session.session.library": (
        {"created", "provenance", "duration_s", "kind", "source", "source_name", "sha256",
         "format", "arm", "trainer_take", "dmp_take"},
        "gesture.json and the provenance it records (the take it came from)"),
    "zeno_session.session.steps": (
        {"arm", "arm_from", "arm_to", "format", "settled_s", "robot_series"},
        "trajectory metadata (a renamed arm, the skeleton's format, the command's settle "
        "time), the scorer's keyword arguments and its params"),
    "zeno_session.session.summary": (
        {"take", "robot_take", "trainer_take", "dmp_take", "robot_series"},
        "scores.csv column names (the row contract), the score take a row is of"),
    "zeno_session.session.export": ({"time"}, "events.jsonl (each event's time)"),
    "zeno_session.session.robot_take": ({"completed"}, "the player's result status"),
}


def test_no_session_module_but_store_and_records_knows_manifest_keys_or_file_names() -> None:
    keys, names = _manifest_keys(), _take_file_names()
    assert {"trainer_take", "playback_status", "stretch_factor", "robot_series"} <= keys
    assert {"take.json", "score.json", "angles.csv", "playback.json"} <= names
    offenders: dict[str, Any] = {}
    stale = []
    for mod, path in _all_modules().items():
        if not mod.startswith("zeno_session.session.") or mod in MANIFEST_OWNERS:
            continue
        allowed = OTHER_DOCUMENT_KEYS.get(mod, (set(), ""))[0]
        used = _keys_used(path, keys)
        bad = {k: lines for k, lines in used.items() if k not in allowed}
        files = [r for r in _manifest_reads(path) if ".manifest" in r]
        tree = ast.parse(path.read_text(encoding="utf-8"))
        files += [f"line {n.lineno}: {n.value!r}" for n in ast.walk(tree)
                  if isinstance(n, ast.Constant) and n.value in names]
        if bad or files:
            offenders[mod] = {**bad, **({"reads/names": files} if files else {})}
        stale += [f"{mod}: {k}" for k in sorted(allowed - set(used))]
    assert not offenders, ("build or read a manifest by key, or name a file of a take (use "
                           f"session.records / session.store): {offenders}")
    assert not stale, f"no longer used: remove from OTHER_DOCUMENT_KEYS: {stale}"


def test_the_key_scan_sees_a_manifest_built_and_read(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text('"""A docstring naming trainer_take is no use of it."""\n'
                     "def f(m):\n    x = {'step': 'dmp', 'trainer_take': 1}\n"
                     "    return m['playback_status'], m.get('fault'), 'retake_of' in m, x\n")
    used = _keys_used(probe, _manifest_keys())
    assert set(used) == {"step", "trainer_take", "playback_status", "fault", "retake_of"}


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
