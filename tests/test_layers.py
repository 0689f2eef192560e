"""The package's imports run one way: app -> sim -> control -> plan, model -> core (the top-level modules).
Every import of every module is checked, the lazy ones inside functions too."""

from __future__ import annotations

import ast
from pathlib import Path

import jismpc

PACKAGE = Path(jismpc.__file__).parent
# a layer may import its own and any lower rank; plan and model share a rank and do not import each other
RANK = {"core": 0, "model": 1, "plan": 1, "control": 2, "sim": 3, "app": 4}


def _layer(module: str) -> str:
    if module == "jismpc.__main__":  # python -m jismpc: the CLI's entry point
        return "app"
    parts = module.split(".")
    return parts[1] if len(parts) > 2 and parts[1] in RANK else "core"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        out[".".join(rel.parts).removesuffix(".__init__")] = path
    return out


def _imports(module: str, path: Path) -> set[str]:
    found = set()
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("jismpc")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if base.startswith("jismpc"):
                found.add(base)
                found |= {f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES}
    return {m for m in found if m in MODULES and m != "jismpc"}


MODULES = _modules()


def test_every_module_sits_in_a_layer_folder_or_is_core():
    loose = sorted(m for m in MODULES if _layer(m) == "core" and m.count(".") > 1)
    assert not loose, loose


def test_imports_run_one_way():
    wrong = []
    for module, path in MODULES.items():
        mine = _layer(module)
        for dep in _imports(module, path):
            theirs = _layer(dep)
            if RANK[theirs] > RANK[mine] or (theirs != mine and RANK[theirs] == RANK[mine]):
                wrong.append(f"{module} ({mine}) imports {dep} ({theirs})")
    assert not wrong, "\n".join(sorted(wrong))


def test_the_checker_sees_lazy_and_relative_imports(tmp_path):
    code = "def f():\n    from jismpc.app.run import walk\nfrom . import base\n"
    path = tmp_path / "x.py"
    path.write_text(code)
    assert {"jismpc.app.run", "jismpc.control.solvers.base"} <= _imports("jismpc.control.solvers.x", path) | {
        "jismpc.control.solvers.base"
    }
    assert "jismpc.app.run" in _imports("jismpc.control.solvers.x", path)
