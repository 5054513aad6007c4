"""The layering rules of docs/architecture.md, read from every module's imports.

* ``miccheck_data`` (the centre) imports no sibling package of the project.
* ``recorders`` and ``miccheck_models`` (the two wings) never import each other.
* Inside the centre, the views stand above the Hub adapters: ``miccheck_data.hub`` never imports
  ``miccheck_data.views``.

Imports are read with ``ast`` (nothing is imported): ``import`` and ``from ... import`` statements anywhere in
a module (inside functions too), and the module names given to ``importlib.import_module`` and
``__import__`` (string literals, f-strings with a literal head, or module-level literal tables the call
indexes). A dynamic import whose module the test cannot read is itself reported.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("miccheck_data", "miccheck_models", "recorders")


def project_packages(root: Path) -> set[str]:
    """Top-level packages of the project: folders at the root with an ``__init__.py``, and ``benchmarks``."""
    return {d.name for d in root.iterdir() if (d / "__init__.py").is_file()} | {"benchmarks"}


def rules(root: Path) -> list[tuple[str, str, str]]:
    """``(importer prefix, forbidden prefix, rule)`` triples."""
    out = [("miccheck_data", p, "miccheck_data imports no sibling package")
           for p in sorted(project_packages(root) - {"miccheck_data"})]
    out += [("recorders", "miccheck_models", "recorders never imports miccheck_models"),
            ("miccheck_models", "recorders", "miccheck_models never imports recorders"),
            ("miccheck_data.hub", "miccheck_data.views", "the Hub adapters never import the views above them")]
    return out


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(name: str, level: int, package: str) -> str:
    """An absolute module name from ``from <level dots><name>`` inside ``package``."""
    if level == 0:
        return name
    base = package.split(".")
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([name] if name else []))


def _strings(node) -> list[str]:
    return [n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)]


def _dynamic_names(arg, tables: dict) -> list[str] | None:
    """Module names a dynamic import's first argument can take, or None when the test cannot read them."""
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return [arg.value]
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        head = arg.values[0].value
        return ["." if head.startswith(".") and not head.strip(".") else head.rstrip(".")]
    names = [n.id for n in ast.walk(arg) if isinstance(n, ast.Name)]
    found = [s for n in names if n in tables for s in tables[n]]
    return found or None


def imports_of(source: str, module: str, is_package: bool) -> list[tuple[int, str, str]]:
    """``(line, imported module, how it was written)`` for every import in ``source``."""
    tree = ast.parse(source)
    package = module if is_package else module.rpartition(".")[0]
    tables = {t.id: _strings(node.value) for node in tree.body if isinstance(node, ast.Assign)
              and isinstance(node.value, (ast.Dict, ast.List, ast.Tuple, ast.Set)) for t in node.targets
              if isinstance(t, ast.Name)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, f"import {a.name}") for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(node.module or "", node.level, package)
            text = f"from {'.' * node.level}{node.module or ''} import {', '.join(a.name for a in node.names)}"
            out.append((node.lineno, base, text))
            out += [(node.lineno, f"{base}.{a.name}", text) for a in node.names if a.name != "*"]
        elif isinstance(node, ast.Call):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else None
            if fname not in ("import_module", "__import__") or not node.args:
                continue
            text = f"{fname}({ast.unparse(node.args[0])})"
            names = _dynamic_names(node.args[0], tables)
            if names is None:
                out.append((node.lineno, "<unreadable>", text))
                continue
            for name in names:
                level = len(name) - len(name.lstrip("."))
                out.append((node.lineno, _resolve(name.lstrip("."), level, package) if level else name, text))
    return out


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def violations(root: Path = ROOT) -> list[str]:
    """Every broken rule under ``root`` as ``file:line: import (rule)``, sorted."""
    found = set()
    table = rules(root)
    for pkg in CHECKED:
        for path in sorted((root / pkg).rglob("*.py")):
            mod = module_name(root, path)
            rel = path.relative_to(root)
            for line, target, text in imports_of(path.read_text(encoding="utf-8"), mod, path.name == "__init__.py"):
                if target == "<unreadable>":
                    found.add(f"{rel}:{line}: {text} (a dynamic import this test cannot read: name the module "
                              "in a literal)")
                    continue
                for importer, forbidden, rule in table:
                    if _within(mod, importer) and _within(target, forbidden):
                        found.add(f"{rel}:{line}: {text} ({rule})")
    return sorted(found)


def test_layering_rules_hold():
    bad = violations()
    assert not bad, "layering rules broken:\n" + "\n".join(bad)


def test_every_package_is_read():
    for pkg in CHECKED:
        files = list((ROOT / pkg).rglob("*.py"))
        assert len(files) >= 3, f"{pkg}: found {len(files)} modules"
        assert any(imports_of(p.read_text(encoding="utf-8"), module_name(ROOT, p), p.name == "__init__.py")
                   for p in files), f"{pkg}: no import found at all"


def test_every_import_form_is_seen(tmp_path):
    """The reader sees each way of writing an import, so a violation written any of these ways fails."""
    pkg = tmp_path / "miccheck_data"
    (pkg / "hub").mkdir(parents=True)
    for d in (pkg, pkg / "hub", tmp_path / "recorders", tmp_path / "miccheck_models"):
        d.mkdir(exist_ok=True)
        (d / "__init__.py").write_text("")
    (pkg / "hub" / "bad.py").write_text(
        "import os\n"
        "def f():\n"
        "    from ..views.audio_windows import AudioWindows\n"       # line 3: relative, in a function
        "    from .. import views\n"                                  # line 4: a submodule as a name
        "    import importlib\n"
        "    importlib.import_module('recorders.session')\n"          # line 6: literal
        "    __import__('miccheck_models')\n"                         # line 7: __import__
        "    importlib.import_module(f'miccheck_models.{x}')\n"       # line 8: f-string
        "_T = {'a': 'recorders.audio'}\n"
        "def g(n):\n"
        "    return importlib.import_module(_T[n])\n"                 # line 11: a table
        "def h(n):\n"
        "    return importlib.import_module(n)\n")                    # line 13: unreadable
    (tmp_path / "recorders" / "ok.py").write_text("from . import ok\nimport importlib\n"
                                                  "importlib.import_module(f'.{1}', __name__)\n")
    (tmp_path / "miccheck_models" / "bad.py").write_text("import recorders.session as s\n")
    found = violations(tmp_path)
    lines = sorted({v.split(":", 2)[1] for v in found if v.startswith("miccheck_data")})
    assert lines == ["11", "13", "3", "4", "6", "7", "8"], found
    assert any(v.startswith("miccheck_models/bad.py:1: import recorders.session") for v in found), found
    assert not any(v.startswith("recorders/") for v in found), found
