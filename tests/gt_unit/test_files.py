"""gt_unit.files: a small configured file is read whole, or refused with its name and the reason."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from gt_unit.errors import FileRefused, GtError
from gt_unit.files import read_small_file


def test_a_small_regular_file_is_read_whole(tmp_path):
    f = tmp_path / "cert.der"
    f.write_bytes(b"\x30\x82abc")
    os.chmod(f, 0o644)
    assert read_small_file(f, "certificate", 16) == b"\x30\x82abc"


def test_a_secret_must_be_owner_only(tmp_path):
    f = tmp_path / "key.pem"
    f.write_bytes(b"k")
    os.chmod(f, 0o640)
    with pytest.raises(FileRefused, match=r"private key .*key\.pem is readable by others \(mode 640; chmod 600\)"):
        read_small_file(f, "private key", 16, owner_only=True)
    os.chmod(f, 0o600)
    assert read_small_file(f, "private key", 16, owner_only=True) == b"k"


@pytest.mark.parametrize("name, match", [
    ("big", r"password file .*big is 17 bytes, too large for a password file \(at most 16\)"),
    ("absent", r"cannot read password file .*absent: No such file or directory"),
    (".", r"password file .* is not a regular file"),
])
def test_what_is_not_a_small_regular_file_is_refused_as_a_gt_error(tmp_path, name, match):
    (tmp_path / "big").write_bytes(b"x" * 17)
    with pytest.raises(FileRefused, match=match) as exc:
        read_small_file(tmp_path / name, "password file", 16)
    assert isinstance(exc.value, GtError)


def test_a_file_that_grows_after_its_size_was_checked_is_read_no_further(tmp_path, monkeypatch):
    p = tmp_path / "grows.pem"
    p.write_bytes(b"x" * 10)
    real_open = Path.open

    def grown_open(self, *a, **k):          # the file is longer by the time it is opened
        if self == p:
            fd = os.open(p, os.O_WRONLY | os.O_APPEND)
            os.write(fd, b"x" * 5000)
            os.close(fd)
        return real_open(self, *a, **k)

    monkeypatch.setattr(Path, "open", grown_open)
    with pytest.raises(FileRefused, match="grew past 100 bytes"):
        read_small_file(p, "certificate", 100)
