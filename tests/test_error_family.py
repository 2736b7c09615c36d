"""One error family and one name per class, read from the code of gt's packages.

* every exception class a package defines on purpose (public name) lives in an ``errors`` module and is a
  `gt_unit.errors.GtError`, so a caller catches all of gt's documented errors with one ``except``;
* no two classes in the tree share a name, so a name says which class it is.
"""
from __future__ import annotations

import ast
import importlib
from collections import defaultdict
from pathlib import Path

import pytest

from gt_unit.errors import GtError

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gt_unit", "gt_ros", "gt_sim", "gt_ident", "gt_control", "gt_bringup", "gt_plant")
BUILTIN_ERRORS = {"Exception", "ValueError", "RuntimeError", "TypeError", "KeyError", "OSError", "LookupError"}


def _classes() -> list[tuple[Path, ast.ClassDef]]:
    out = []
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg / pkg).rglob("*.py")):
            tree = ast.parse(p.read_text(encoding="utf-8"), filename=str(p))
            out += [(p, n) for n in tree.body if isinstance(n, ast.ClassDef)]
    return out


def _base_names(node: ast.ClassDef) -> set[str]:
    names = set()
    for b in node.bases:
        names.add(b.attr if isinstance(b, ast.Attribute) else getattr(b, "id", ""))
    return names


def _is_exception(node: ast.ClassDef, known: set[str]) -> bool:
    return bool(_base_names(node) & (BUILTIN_ERRORS | known)) or node.name.endswith("Error")


def _exceptions() -> list[tuple[Path, ast.ClassDef]]:
    found: list[tuple[Path, ast.ClassDef]] = []
    known: set[str] = {"GtError"}
    classes = _classes()
    for _ in range(3):  # subclasses of subclasses
        found = [(p, n) for p, n in classes if _is_exception(n, known)]
        known |= {n.name for _, n in found}
    return found


def _module(p: Path) -> str:
    rel = p.relative_to(ROOT).with_suffix("")
    return ".".join(rel.parts[1:])


def test_the_walk_finds_the_error_classes():
    names = {n.name for _, n in _exceptions()}
    assert {"GtError", "ProfileError", "IdentificationError", "CobraError", "BagError", "H2AssumptionError"} <= names


def test_every_public_error_lives_in_an_errors_module():
    misplaced = [f"{p.relative_to(ROOT)}:{n.lineno}: {n.name}" for p, n in _exceptions()
                 if not n.name.startswith("_") and p.stem != "errors"]
    assert not misplaced, "error classes outside an errors module:\n" + "\n".join(misplaced)


@pytest.mark.parametrize("module", sorted({_module(p) for p, n in _exceptions() if p.stem == "errors"}))
def test_every_error_is_a_gt_error(module):
    mod = importlib.import_module(module)
    for name in mod.__all__:
        cls = getattr(mod, name)
        if isinstance(cls, type) and issubclass(cls, BaseException):
            assert issubclass(cls, GtError) and issubclass(cls, ValueError), f"{module}.{name}"


def test_runtime_failures_stay_runtime_errors():
    from gt_control.errors import H2SynthesisError
    from gt_ident.dashboard.errors import DashboardServerError
    from gt_ident.fleet.errors import EngineError

    for cls in (H2SynthesisError, DashboardServerError, EngineError):
        assert issubclass(cls, RuntimeError) and issubclass(cls, GtError), cls


def test_no_two_classes_share_a_name():
    where = defaultdict(list)
    for p, n in _classes():
        where[n.name].append(f"{p.relative_to(ROOT)}:{n.lineno}")
    dup = {k: v for k, v in where.items() if len(v) > 1}
    assert not dup, "classes with the same name: " + "; ".join(f"{k} at {', '.join(v)}" for k, v in sorted(dup.items()))
