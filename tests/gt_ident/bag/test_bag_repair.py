"""`gt-bag repair` and `gt-bag info`: a bag whose writer was killed with -9, one truncated at 50 % and one
with a corrupt chunk are repaired; then rosbags' AnyReader and the mcap package's seeking reader (CRCs
checked) read every message gt's own reader recovers from the damaged bag -- the same bytes, times and
topics -- and metadata.yaml matches the files."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from gt_ident.tools.bag import main as gt_bag
from gt_ident.bag.reader import index_bag, stream_messages
from gt_ident.bag.repair import repair_bag

ROOT = Path(__file__).resolve().parents[3]
PREFIXES = [ROOT / "ros2_ws" / "install" / "gt_interfaces", ROOT / ".venv"]

WRITER = textwrap.dedent("""
    import sys, time
    sys.path[:0] = [{src!r}, {helpers!r}]
    from bag_craft import SIG, counting_sample, signals_typestore
    from gt_ident.bag.format import DEFAULT_QOS, LATCHED, BagWriter, TopicSpec, message_definition
    ts = signals_typestore()
    w = BagWriter({bag!r}, chunk_size=4096, max_bytes=60_000, metadata_period_s=0.05)
    w.add_topic(TopicSpec("/gt/signals", SIG, (DEFAULT_QOS,), definition=message_definition(SIG, {prefixes!r})))
    w.add_topic(TopicSpec("/gt/ident/valve_health", "p/msg/V", (LATCHED,), definition="float64 tau\\n"))
    k = 0
    while k < {n}:
        w.write("/gt/signals", k * 100_000_000, counting_sample(ts, k))
        if k % 50 == 49:
            w.write("/gt/ident/valve_health", k * 100_000_000 + 1, b"\\x00\\x01\\x00\\x00" + bytes(8))
            w.flush()
        if k == {announce}:
            print("running", flush=True)
        if k > {announce}:
            time.sleep(0.0005)
        k += 1
    w.close()
""")


def _write(bag: Path, n: int, announce: int = -1) -> subprocess.Popen:
    code = WRITER.format(src=str(ROOT / "gt_ident"), helpers=str(ROOT / "tests" / "gt_ident"),
                         bag=str(bag), prefixes=[str(p) for p in PREFIXES], n=n, announce=announce)
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def _recovered(bag: Path) -> list[tuple[str, int, bytes]]:
    return sorted((m.topic, m.log_time_ns, m.data) for m in stream_messages(index_bag(bag)))


def _anyreader(bag: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as r:
        return sorted((c.topic, t, bytes(raw)) for c, t, raw in r.messages())


def _mcap_seeking(bag: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import SeekingReader

    out = []
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as fh:
            r = SeekingReader(fh, validate_crcs=True)
            assert r.get_summary() is not None and r.get_summary().chunk_indexes, f
            out += [(ch.topic, m.log_time, bytes(m.data)) for _, ch, m in r.iter_messages()]
    return sorted(out)


def _check_repaired(bag: Path, before: list) -> None:
    assert _anyreader(bag) == before
    assert _mcap_seeking(bag) == before
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {t: sum(1 for m in before if m[0] == t) for t in counts} and info["message_count"] == len(before)
    ix = index_bag(bag)
    assert not ix.losses and all(f.complete for f in ix.files) and not ix.notes, (ix.losses, ix.notes)


@pytest.fixture(scope="module")
def killed_bag(tmp_path_factory):
    bag = tmp_path_factory.mktemp("k") / "killed"
    p = _write(bag, n=10**7, announce=3000)
    try:
        assert p.stdout.readline().strip() == "running"
        time.sleep(0.3)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
    assert p.returncode == -signal.SIGKILL
    return bag


def test_a_bag_killed_with_minus_9_is_repaired_for_outside_readers(killed_bag, tmp_path):
    from mcap.exceptions import McapError

    bag = tmp_path / "killed"
    import shutil

    shutil.copytree(killed_bag, bag)
    before = _recovered(bag)
    assert len(before) > 3000
    last = sorted(bag.glob("*.mcap"))[-1]
    with open(last, "rb") as fh, pytest.raises(McapError):               # what the issue reports today
        from mcap.reader import SeekingReader

        list(SeekingReader(fh, validate_crcs=True).iter_messages())
    rc = gt_bag(["repair", str(bag)])
    assert rc == 0
    _check_repaired(bag, before)
    assert (bag / f"{last.name}.orig").read_bytes() == (killed_bag / last.name).read_bytes()    # kept as it was
    assert (bag / "metadata.yaml.orig").read_bytes() == (killed_bag / "metadata.yaml").read_bytes()


def test_a_bag_truncated_at_half_and_one_with_a_corrupt_chunk(tmp_path, capsys):
    bag = tmp_path / "half"
    p = _write(bag, n=4000)
    assert p.wait(120) == 0
    files = sorted(bag.glob("*.mcap"), key=lambda f: int(f.stem.rsplit("_", 1)[1]))
    total = sum(f.stat().st_size for f in files)
    # cut the bag at 50 % of its bytes: later files go, the file at the cut is truncated
    keep, acc = [], 0
    for f in files:
        if acc + f.stat().st_size <= total // 2:
            keep.append(f)
            acc += f.stat().st_size
        elif acc < total // 2:
            data = f.read_bytes()
            f.write_bytes(data[:total // 2 - acc])
            acc = total // 2
        else:
            f.unlink()
    corrupt = keep[0]
    data = bytearray(corrupt.read_bytes())
    data[len(data) // 2:len(data) // 2 + 32] = bytes(32)                       # a damaged chunk in a finished file
    corrupt.write_bytes(bytes(data))
    ix = index_bag(bag)
    before = _recovered(bag)
    assert any("truncated" in x.reason for x in ix.losses) and any("corrupt chunk" in x.reason for x in ix.losses)
    assert 1500 < len(before) < 0.55 * 4080                                    # about half of the messages
    assert gt_bag(["info", str(bag), "--strict"]) == 1
    out = capsys.readouterr().out
    assert "Not finished" in out and "Lost:" in out and "/gt/signals" in out
    repaired = tmp_path / "repaired"
    assert gt_bag(["repair", str(bag), "-o", str(repaired)]) == 0
    out = capsys.readouterr().out
    assert "are gone" in out and "lost:" in out                                 # the report says what was lost
    _check_repaired(repaired, before)
    report = repair_bag(bag, output=tmp_path / "again")
    assert report.messages == len(before) and report.lost_vs_metadata["/gt/signals"] == 4000 - sum(
        1 for m in before if m[0] == "/gt/signals")
    assert index_bag(bag).message_count == len(before)                          # -o leaves the input alone
    assert gt_bag(["info", str(repaired), "--strict"]) == 0


def test_gt_bag_turns_bad_bags_into_a_message_and_exit_2(tmp_path, capsys):
    assert gt_bag(["info", str(tmp_path / "nothing")]) == 2
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk_0.mcap").write_bytes(b"not an mcap file at all")
    assert gt_bag(["info", str(tmp_path / "junk")]) == 2
    assert gt_bag(["repair", str(tmp_path / "junk")]) == 2
    err = capsys.readouterr().err
    assert err.count("gt-bag:") == 3 and "Traceback" not in err and "no MCAP magic" in err
    assert not (tmp_path / "junk" / ".gt-bag-repair").exists()                # nothing half-written left
    assert (tmp_path / "junk" / "junk_0.mcap").read_bytes() == b"not an mcap file at all"
