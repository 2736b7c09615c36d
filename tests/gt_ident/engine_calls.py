"""Calls with task dependencies for the fleet engine tests (serial in test_fleet.py, on a real cluster in
tests/integration/test_fleet_dask.py). Builtins only, so the worker processes can unpickle them."""
from __future__ import annotations

from gt_ident.fleet.engine import Call, Ref

DEPENDENT_CALLS = [Call("a", int, ("2",)), Call("b", int, ("no number",)), Call("c", pow, (Ref("a"), 3)),
                   Call("d", pow, (Ref("b"), 3)), Call("e", dict, (), {"x": Ref("a")}), Call("f", pow, (Ref("d"), 2))]


def check_dependent_results(out: dict) -> None:
    """A dependency's result is the argument; a failed dependency fails its dependents with its error."""
    assert out["a"] == 2 and out["c"] == 8 and out["e"] == {"x": 2}
    for name in ("b", "d", "f"):
        assert isinstance(out[name], ValueError) and "no number" in str(out[name]), (name, out[name])
