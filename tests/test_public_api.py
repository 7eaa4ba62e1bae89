"""`simbench` uses only `chronofuse`'s public API, and every public name of `chronofuse` has one import path.

Read from the source with `ast` (nothing is imported). The rules:

1. **Public API only.** In every ``simbench/**/*.py``, each ``from M import N`` with ``M`` = ``chronofuse`` or
   ``chronofuse.*`` (at any depth of the file, function-local imports included) needs a literal ``__all__`` (a list
   or tuple of strings) in M's source file (``chronofuse/a/b.py`` or ``chronofuse/a/b/__init__.py``) that contains
   ``N``. ``import chronofuse...`` (a module object whose attribute uses cannot be checked) is not allowed.
2. **One import path per public name.** A name in the ``__all__`` of a `chronofuse` module is bound there by a
   ``def``, ``class`` or assignment, or, in a package ``__init__.py`` only, imported from a module inside that
   package (``chronofuse.eval`` may list ``chronofuse.eval.api.make_pairs``, but not ``chronofuse.units``' names).
   So a public name is reachable as ``module.name`` and at most also as ``package.name``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "chronofuse" / "__init__.py").is_file())


def _module_file(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _all_of(tree: ast.Module) -> list[str] | None:
    for node in tree.body:
        if isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and node.value is not None:
                value = ast.literal_eval(node.value)
                assert isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)
                return list(value)
    return None


def _public(module: str) -> set[str] | None:
    path = _module_file(module)
    if path is None:
        return None
    names = _all_of(ast.parse(path.read_text(encoding="utf-8")))
    return None if names is None else set(names)


def api_violations(package: str = "simbench") -> list[str]:
    """Rule 1: every chronofuse import of the `package` tree that is not a public name, as 'file:line: what'."""
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                out += [f"{rel}:{node.lineno}: import {a.name} (use from-imports of public names)"
                        for a in node.names if a.name == "chronofuse" or a.name.startswith("chronofuse.")]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                    node.module == "chronofuse" or node.module.startswith("chronofuse.")):
                public = _public(node.module)
                for a in node.names:
                    if public is None or a.name not in public:
                        why = f"{node.module} has no __all__" if public is None else f"not in {node.module}.__all__"
                        out.append(f"{rel}:{node.lineno}: {node.module}.{a.name} ({why})")
    return sorted(out)


def _bound_names(tree: ast.Module) -> tuple[set[str], dict[str, str]]:
    """Top-level names defined in a module, and imported name -> absolute module it comes from."""
    defined, imported = set(), {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for t in node.targets if isinstance(node, ast.Assign) else [node.target]:
                defined |= {n.id for n in ast.walk(t) if isinstance(n, ast.Name)}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            imported.update({(a.asname or a.name): node.module for a in node.names})
    return defined, imported


def reexport_violations(package: str = "chronofuse") -> list[str]:
    """Rule 2: names in a `package` module's __all__ that are neither defined there nor (package __init__ only)
    imported from inside that package."""
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = _all_of(tree)
        if names is None:
            continue
        rel = path.relative_to(ROOT)
        defined, imported = _bound_names(tree)
        pkg = ".".join(rel.parent.parts)
        for n in names:
            src = imported.get(n)
            if n in defined:
                continue
            if src is not None and path.name == "__init__.py" and src.startswith(pkg + "."):
                continue
            out.append(f"{rel}: __all__ lists {n!r}, " + (f"re-exported from {src}" if src else "not bound there"))
    return out


def test_simbench_imports_only_public_chronofuse_names():
    assert api_violations() == []


def test_every_public_chronofuse_name_has_one_home():
    assert reexport_violations() == []


def test_the_rules_catch_a_violation(tmp_path, monkeypatch):
    """The checks are not vacuous: a planted private import and a planted cross-package re-export are reported."""
    (tmp_path / "chronofuse" / "eval").mkdir(parents=True)
    (tmp_path / "chronofuse" / "__init__.py").write_text("")
    (tmp_path / "chronofuse" / "eval" / "__init__.py").write_text(
        "from chronofuse.eval.api import make_pairs\nfrom chronofuse.units import ms_to_us\n"
        "__all__ = ['make_pairs', 'ms_to_us']\n")
    (tmp_path / "chronofuse" / "eval" / "api.py").write_text("def make_pairs():\n    pass\n\n\ndef _private():\n"
                                                             "    pass\n\n\n__all__ = ['make_pairs']\n")
    (tmp_path / "simbench").mkdir()
    (tmp_path / "simbench" / "x.py").write_text("from chronofuse.eval import make_pairs\n"
                                                "def f():\n    from chronofuse.eval.api import _private\n"
                                                "import chronofuse.eval\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert api_violations() == ["simbench/x.py:3: chronofuse.eval.api._private (not in chronofuse.eval.api.__all__)",
                                "simbench/x.py:4: import chronofuse.eval (use from-imports of public names)"]
    assert reexport_violations() == ["chronofuse/eval/__init__.py: __all__ lists 'ms_to_us', re-exported from "
                                     "chronofuse.units"]
