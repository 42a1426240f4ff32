"""The architecture stays visible: no module imports a higher layer (lazy imports included).

Layers, bottom to top (``shared/STYLE.md``):
0 utilities (errors, units, progress) -> 1 physics kernels -> 2 model data, the solver, carriers,
FE bridge, breakpoint specs, carrier files -> 3 UQ, statistics, levels, the runner -> 4 the study
(config, stages, result) -> 5 leaves: results I/O, report, plots, CLI, the public face.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "impmob_uq"

LAYERS = [  # (module prefix, layer); the longest matching prefix wins
    ("impmob_uq.errors", 0), ("impmob_uq.units", 0), ("impmob_uq.progress", 0),
    ("impmob_uq.physics", 1),
    ("impmob_uq.model", 2), ("impmob_uq.spectra", 2), ("impmob_uq.solver", 2), ("impmob_uq.carriers", 2),
    ("impmob_uq.fe", 2), ("impmob_uq.levels.spec", 2), ("impmob_uq.io.carrier_file", 2),
    ("impmob_uq.io.publish", 2), ("impmob_uq.paper_data", 2), ("impmob_uq.examples", 2),
    ("impmob_uq.equipment", 2), ("impmob_uq.io.nastran", 2), ("impmob_uq.io.equipment_files", 2),
    ("impmob_uq.io.frf_files", 2), ("impmob_uq.io.equipment_files_cb", 2), ("impmob_uq.io.carrier_cache", 2),
    ("impmob_uq.uq", 3), ("impmob_uq.stats", 3), ("impmob_uq.levels", 3), ("impmob_uq.runner", 3),
    ("impmob_uq.study", 4),
    ("impmob_uq.io.results", 5), ("impmob_uq.study.report", 5), ("impmob_uq.study.plots", 5),
    ("impmob_uq.study.plots_levels", 5), ("impmob_uq.study.report_load_cases", 5),
    ("impmob_uq.cli", 5), ("impmob_uq", 5),
]


def layer(module: str) -> int:
    best = max((p for p, _ in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return dict(LAYERS)[best]


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path) -> set[str]:
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("impmob_uq")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.startswith("impmob_uq"):
                # "from . import summaries" imports the submodule
                subs = [f"{mod}.{a.name}" for a in node.names]
                found |= {s for s in subs if (PACKAGE.parent / (s.replace(".", "/") + ".py")).exists()
                          or (PACKAGE.parent / s.replace(".", "/")).is_dir()} or {mod}
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


@pytest.mark.parametrize("path", MODULES, ids=[_module_name(p) for p in MODULES])
def test_no_module_imports_a_higher_layer(path):
    name = _module_name(path)
    if name == "impmob_uq":  # the public face re-exports from every layer
        return
    mine = layer(name)
    upward = sorted(m for m in _imports(path) if m != "impmob_uq" and layer(m) > mine)
    assert not upward, f"{name} (layer {mine}) imports higher layers: {[(m, layer(m)) for m in upward]}"


def test_layer_table_covers_the_package():
    assert layer("impmob_uq.study.run") == 4
    assert layer("impmob_uq.study.report") == 5
    assert layer("impmob_uq.levels.spec") == 2
    assert layer("impmob_uq.levels.envelope") == 3
