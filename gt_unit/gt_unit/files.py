"""The small files gt is configured with (a certificate, a private key, a password file), read whole.

`read_small_file` refuses, with `FileRefused` naming the file and why, what is not a regular file, cannot be
read, is larger than its bound or -- for a secret (``owner_only``) -- may be read by others than its owner.
Callers turn the refusal into their own error (CertificateError, ProfileError) with the same message.
"""
from __future__ import annotations

import stat
from pathlib import Path

from gt_unit.errors import FileRefused

__all__ = ["FileRefused", "read_small_file"]


def read_small_file(path: str | Path, what: str, max_bytes: int, *, owner_only: bool = False) -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes``, owner-only when ``owner_only``;
    ``what`` names it in the refusal ("private key /k.pem is readable by others (mode 644; chmod 600)")."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise FileRefused(f"{what} {p} is not a regular file")
        if owner_only and st.st_mode & 0o077:
            raise FileRefused(f"{what} {p} is readable by others (mode {stat.S_IMODE(st.st_mode):o}; chmod 600)")
        if st.st_size > max_bytes:
            raise FileRefused(f"{what} {p} is {st.st_size} bytes, too large for a {what} (at most {max_bytes})")
        with p.open("rb") as fh:              # at most max_bytes + 1: a file that grows after stat() stays bounded
            data = fh.read(max_bytes + 1)
        if len(data) > max_bytes:
            raise FileRefused(f"{what} {p} grew past {max_bytes} bytes while it was read")
        return data
    except OSError as exc:
        raise FileRefused(f"cannot read {what} {p}: {exc.strerror}") from None
