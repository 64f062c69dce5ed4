"""The layout of ``monitor``: imports run one way (logs <- pipeline <- model <- daemon), no import
cycle, ``monitor`` never imports ``training`` or ``sitl``, and no function runs past 80 lines."""

from __future__ import annotations

import ast
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MONITOR = ROOT / "monitor"
MAX_FUNCTION_LINES = 80

# package -> the packages it must not import (anywhere in a module, lazy imports included)
FORBIDDEN = {
    "monitor.errors": ("monitor.",),
    "monitor.validate": ("monitor.logs", "monitor.pipeline", "monitor.model", "monitor.daemon"),
    "monitor.logs": ("monitor.pipeline", "monitor.model", "monitor.daemon", "monitor.decision"),
    "monitor.pipeline": ("monitor.model", "monitor.daemon", "monitor.decision"),
    "monitor.decision": ("monitor.model", "monitor.daemon"),
    "monitor.model": ("monitor.daemon",),
    "monitor": ("training", "sitl"),
}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = sorted(_module_name(p) for p in MONITOR.rglob("*.py"))


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported module) of every import statement in the file."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out += [(node.lineno, node.module)]
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def _owner_rules(module: str) -> list[str]:
    banned: list[str] = []
    for pkg, targets in FORBIDDEN.items():
        if module == pkg or module.startswith(pkg + "."):
            banned += targets
    return banned


def _is_banned(target: str, banned: list[str]) -> bool:
    return any(target == b.rstrip(".") or target.startswith(b.rstrip(".") + ".") for b in banned)


def test_imports_run_one_way() -> None:
    bad = []
    for path in sorted(MONITOR.rglob("*.py")):
        module = _module_name(path)
        banned = _owner_rules(module)
        for line, target in _imports(path):
            if _is_banned(target, banned) and not target.startswith(module):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert bad == []


def test_the_rules_catch_a_wrong_import() -> None:
    assert _is_banned("monitor.daemon.engine", _owner_rules("monitor.logs.decode"))
    assert _is_banned("training.model", _owner_rules("monitor.model.infer"))
    assert not _is_banned("monitor.logs.logdata", _owner_rules("monitor.pipeline.timeline"))


def _import_alone(module: str) -> tuple[str, int, str]:
    proc = subprocess.run(
        [sys.executable, "-c", f"import {module}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    return module, proc.returncode, proc.stderr[-1500:]


def test_every_module_imports_alone_in_a_fresh_interpreter() -> None:
    """A cycle shows as an ImportError (partially initialised module) when the module that
    closes it is the first one imported; each module is therefore imported first, alone."""
    with ThreadPoolExecutor(max_workers=4) as pool:
        results = list(pool.map(_import_alone, MODULES))
    failed = [f"{m}: {err}" for m, rc, err in results if rc != 0]
    assert failed == []
    assert len(results) == len(MODULES) > 30


def _long_functions(folder: Path) -> list[str]:
    out = []
    for path in sorted(folder.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                assert node.end_lineno is not None
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    return out


def test_no_long_function_in_monitor() -> None:
    assert _long_functions(MONITOR) == []


def test_no_long_function_in_training() -> None:
    assert _long_functions(ROOT / "training") == []
