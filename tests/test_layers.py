"""The layer order of docs/design.md section 2, enforced with import-linter on the installed
source: its contracts live in pyproject.toml ([tool.importlinter])."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _lint(config: Path) -> int:
    from importlinter.cli import lint_imports

    return lint_imports(config_filename=str(config), no_cache=True)


def test_layer_contracts_are_kept():
    assert _lint(ROOT / "pyproject.toml") == 0


def test_a_library_module_importing_a_stage_breaks_the_contract(tmp_path, monkeypatch):
    # the same contracts on a copy of the tree with one upward import added must fail
    for pkg in ("pipelines", "acgpr_cli"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    bad = tmp_path / "pipelines" / "survey" / "upward.py"
    bad.write_text("from pipelines.stages import upstream  # noqa: F401\n")
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [m for m in list(sys.modules) if m == "pipelines" or m.startswith(("pipelines.", "acgpr_cli"))]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.chdir(tmp_path)
    assert _lint(tmp_path / "pyproject.toml") == 1


def test_no_function_is_longer_than_80_lines():
    """The house rule (docs/design.md section 1): every Python function of the package, the
    command line and the benchmarks fits in 80 lines (the C kernel is not Python)."""
    import ast

    too_long = []
    for folder in ("pipelines", "acgpr_cli", "benchmarks"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > 80:
                        too_long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert too_long == []
