"""gt-ssi and gt-bag turn bad bags (and a --report that is a file) into a message and exit 2, never a
traceback; mutated bags through gt-ssi end in 0, 2 or 3."""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from bag_craft import channel, f64_message, message, schema, write

from gt_ident.tools.bag import main as gt_bag
from gt_ident.tools.ssi import main as gt_ssi

ARGS = ["--inputs", "x", "--outputs", "x", "--topic", "/x", "--no-progress", "--order", "1", "--rows", "2"]


def _cases(tmp_path):
    good = write(tmp_path / "good" / "good_0.mcap", schema(1, "p/msg/X", "float64 x\n"), channel(1, 1, "/x"),
                 *(message(1, k, f64_message(float(k))) for k in range(50))).parent
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk_0.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(5))
    esc = tmp_path / "escape"
    esc.mkdir()
    (esc / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "relative_file_paths": ["../good/good_0.mcap"]}}))
    return {"missing": tmp_path / "nope", "junk": junk, "escape": esc, "good": good}


@pytest.mark.parametrize("case", ["missing", "junk", "escape"])
def test_bad_bags_exit_2_with_a_message(tmp_path, capsys, case):
    bag = _cases(tmp_path)[case]
    assert gt_ssi([str(bag), *ARGS]) == 2
    assert gt_bag(["info", str(bag)]) == 2
    err = capsys.readouterr().err
    assert "gt-ssi:" in err and "gt-bag:" in err and "Traceback" not in err
    if case == "escape":
        assert "no .mcap files" in err                                       # ../good was not followed


def test_report_pointing_at_a_file_exits_2(tmp_path, capsys):
    good = _cases(tmp_path)["good"]
    f = tmp_path / "report.txt"
    f.write_text("x")
    assert gt_ssi([str(good), *ARGS, "--report", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert f.read_text() == "x"


def test_mutated_bags_through_gt_ssi_never_raise(tmp_path, capsys):
    good = _cases(tmp_path)["good"] / "good_0.mcap"
    data = good.read_bytes()
    rng = np.random.default_rng(7)
    codes = []
    for i in range(60):
        d = bytearray(data)
        for _ in range(int(rng.integers(1, 6))):
            d[int(rng.integers(8, len(d)))] = int(rng.integers(256))
        if rng.random() < 0.3:
            d = d[:int(rng.integers(8, len(d)))]
        bag = tmp_path / f"m{i}"
        bag.mkdir()
        (bag / f"m{i}_0.mcap").write_bytes(bytes(d))
        codes.append(gt_ssi([str(bag), *ARGS]))
    capsys.readouterr()
    assert set(codes) <= {0, 2, 3} and 2 in codes
