"""OuterJoin: the outer-loop command answering sample k is applied at k + 1, whatever the arrival order."""
from __future__ import annotations

import numpy as np
import pytest

from gt_ident.online.outer import OuterJoin


def _feed(events):
    j, out = OuterJoin(max_wait=5), []
    for kind, k, v in events:
        out += j.command(k, v) if kind == "c" else j.sample(k, v)
    return j, out


def test_any_interleaving_gives_each_sample_the_command_applied_at_it():
    rng = np.random.default_rng(3)
    n = 200
    fuel = rng.normal(size=n)
    events = [("c", k, fuel[k]) for k in range(n)] + [("s", k, f"row{k}") for k in range(1, n + 1)]
    # commands and samples interleaved at random, each stream in its own order, command k before sample k+2
    cmds = [e for e in events if e[0] == "c"]
    smps = [e for e in events if e[0] == "s"]
    merged, i, s = [], 0, 0
    while i < len(cmds) or s < len(smps):
        if s < len(smps) and (i >= len(cmds) or (rng.random() < 0.5 and smps[s][1] <= cmds[i][1] + 2)):
            merged.append(smps[s])
            s += 1
        else:
            merged.append(cmds[i])
            i += 1
    j, out = _feed(merged)
    assert [k for k, _, _ in out] == list(range(1, n + 1))            # every sample, in order
    assert all(row == f"row{k}" for k, row, _ in out)
    np.testing.assert_array_equal([f for _, _, f in out], fuel[:n])   # sample k got command k - 1
    assert j.missing == 0


def test_lost_command_holds_the_previous_one_and_is_counted():
    ev = [("c", 0, 1.0), ("s", 1, "a"), ("s", 2, "b"), ("c", 2, 3.0), ("s", 3, "c")]   # command 1 lost
    j, out = _feed(ev)
    assert out == [(1, "a", 1.0), (2, "b", 1.0), (3, "c", 3.0)] and j.missing == 1


def test_without_an_outer_loop_samples_pass_at_once_with_zero_and_waits_are_bounded():
    j, out = _feed([("s", 1, "a"), ("s", 2, "b")])
    assert out == [(1, "a", 0.0), (2, "b", 0.0)] and j.missing == 0
    j, out = _feed([("c", 0, 2.0)] + [("s", k, k) for k in range(1, 9)])  # the controller stopped answering
    assert [k for k, _, _ in out] == [1, 2, 3] and all(f == 2.0 for _, _, f in out)
    assert j.missing == 2
    with pytest.raises(ValueError):
        OuterJoin(0)


def test_a_restart_of_the_stream_rejoins():
    ev = [("c", k, float(k)) for k in range(1000, 1010)] + [("s", 1010, "x")]
    ev += [("c", 0, 7.0), ("s", 1, "y")]
    j, out = _feed(ev)
    assert out[-1] == (1, "y", 7.0)
