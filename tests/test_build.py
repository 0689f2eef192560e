"""The build: a plain shared library inside the package, whose C API is exactly what _core.py declares."""

from __future__ import annotations

import importlib.metadata
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pycparser import c_ast, c_generator, c_parser

import jismpc
from jismpc import _core

ROOT = Path(__file__).resolve().parents[1]
HEADER = ROOT / "csrc" / "include" / "jismpc_core.h"
EXTENSION_PATTERNS = ("*.cpython-*.so", "*.abi3.so", "*.pyd", "*.cpython-*.dylib")


def _c_nodes(text: str) -> list:
    """Top-level nodes of C source, comments, preprocessor lines and extern "C" removed."""
    text = re.sub(r"/\*.*?\*/|//[^\n]*", "", text, flags=re.S)
    lines = [line for line in text.splitlines() if not line.lstrip().startswith("#")]
    text = "\n".join(lines).replace('extern "C" {', "").replace("JISMPC_API", "")
    text = re.sub(r"^\}\s*$", "", text, flags=re.M)
    return c_parser.CParser().parse(text).ext


def c_declarations(text: str) -> dict[str, str]:
    """Function declarations of C source, rendered canonically."""
    generator = c_generator.CGenerator()
    return {node.name: generator.visit(node) for node in _c_nodes(text) if isinstance(node, c_ast.Decl)}


def c_typedefs(text: str) -> dict[str, str]:
    """Typedefs of C source, rendered canonically: the structs passed by pointer."""
    generator = c_generator.CGenerator()
    return {node.name: generator.visit(node) for node in _c_nodes(text) if isinstance(node, c_ast.Typedef)}


def c_constants(text: str) -> dict[str, int]:
    return {name: int(value) for name, value in re.findall(r"#define\s+(JISMPC_\w+)\s+(-?\d+)\s*$", text, flags=re.M)}


def exported_symbols(library: Path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True, text=True, check=True)
    return {line.split()[-1] for line in out.stdout.splitlines() if line.strip()}


def has_cmeel_eigen() -> bool:
    try:
        importlib.metadata.distribution("cmeel-eigen")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def test_header_declarations_match_the_cdef():
    header = HEADER.read_text()
    declared = c_declarations(header)
    assert declared == c_declarations(_core.CDEF)
    # 14: the working-set KKT solver (5 functions) went with jismpc.control.solvers, the lifted QP's 3 with it
    assert len(declared) == 14
    assert c_typedefs(header) == c_typedefs(_core.CDEF)  # same struct layouts
    assert c_constants(header) == c_constants(_core.CDEF) and len(c_constants(header)) == 8
    for name in declared:
        getattr(_core.lib, name)  # resolves in the loaded library


def test_package_folder_holds_the_library_and_no_extension_module():
    folder = Path(jismpc.__file__).resolve().parent
    assert _core.LIBRARY.resolve().parent == folder and _core.LIBRARY.is_file()
    assert not [p for pattern in EXTENSION_PATTERNS for p in folder.rglob(pattern)]
    try:
        dist = importlib.metadata.distribution("jismpc")
    except importlib.metadata.PackageNotFoundError:
        return
    if Path(dist.locate_file("jismpc/__init__.py")).resolve() == Path(jismpc.__file__).resolve():
        recorded = {str(f) for f in dist.files or ()}
        assert f"jismpc/{_core.LIBRARY.name}" in recorded  # installed by the wheel, in the package folder


def test_versions_agree():
    tomllib = pytest.importorskip("tomllib")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert _core.version() == project["version"] == jismpc.__version__


@pytest.mark.skipif(shutil.which("nm") is None, reason="needs binutils' nm")
def test_library_exports_only_the_c_api():
    assert exported_symbols(_core.LIBRARY) == set(c_declarations(HEADER.read_text()))


@pytest.mark.skipif(shutil.which("cmake") is None or shutil.which("nm") is None, reason="needs cmake and nm")
def test_cmake_builds_the_core_from_scratch(tmp_path):
    """Configure + build in a fresh directory with this interpreter (Eigen: the system's, else cmeel-eigen)."""
    configure = subprocess.run(
        ["cmake", "-S", str(ROOT), "-B", str(tmp_path), f"-DPython_EXECUTABLE={sys.executable}"],
        capture_output=True,
        text=True,
    )
    if configure.returncode != 0 and "Eigen3 >= 3.3 not found" in configure.stderr and not has_cmeel_eigen():
        pytest.skip("no Eigen for CMake here: neither a system Eigen nor the cmeel-eigen wheel")
    assert configure.returncode == 0, configure.stdout + configure.stderr
    assert "jismpc: Eigen 3." in configure.stdout
    build = subprocess.run(["cmake", "--build", str(tmp_path)], capture_output=True, text=True)
    assert build.returncode == 0, build.stdout + build.stderr
    built = next(tmp_path.glob(f"{_core.LIBRARY.name}*"))
    assert exported_symbols(built) == set(c_declarations(HEADER.read_text()))
