"""h5py belongs to ``dq_datasets/hdf5/``: every other module of the project's packages goes through
its reader / writer / bulk-read API (tests and benchmarks may still build corrupt fixtures with it)."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ALLOWED = ROOT / "dq_datasets" / "hdf5"


def _packages() -> list[Path]:
    """The installed packages (pyproject's ``packages.find.include``), as folders."""
    include = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]["include"]
    return [ROOT / name.rstrip("*") for name in include if (ROOT / name.rstrip("*")).is_dir()]


def h5py_imports(source: str) -> list[int]:
    """Lines of ``source`` that import h5py (``import h5py[.x]``, ``from h5py[.x] import ...``)."""
    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import) and any(a.name == "h5py" or a.name.startswith("h5py.") for a in node.names):
            lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and node.module.split(".")[0] == "h5py":
            lines.append(node.lineno)
    return lines


def test_the_scan_sees_every_import_form() -> None:
    src = "import os\nimport h5py\nimport h5py.h5g as g\nfrom h5py import File\ndef f():\n    from h5py.h5d import open\n"
    assert h5py_imports(src) == [2, 3, 4, 6]
    assert h5py_imports("import h5pyx\nfrom .h5py import x\n# import h5py\ns = 'import h5py'\n") == []


def test_no_module_outside_dq_datasets_hdf5_imports_h5py() -> None:
    packages = _packages()
    assert ROOT / "dq_datasets" in packages and len(packages) >= 8
    found = []
    scanned = 0
    for pkg in packages:
        for path in sorted(pkg.rglob("*.py")):
            if ALLOWED in path.parents:
                continue
            scanned += 1
            found += [f"{path.relative_to(ROOT)}:{line}" for line in h5py_imports(path.read_text())]
    assert scanned > 50
    assert found == [], f"raw h5py outside dq_datasets/hdf5 (use RobomimicReader / DemoReads / RobomimicWriter): {found}"
