"""Per-task results on disk: keyed by content hash + configuration, written atomically (no ROS).

A task's result is one Parquet file ``DIR/tasks/<key>.parquet``. The key is the sha256 of the data file's
content hash, the task kind and the full configuration (profile, window, baseline, code version), so a
rerun finds finished work and any change of configuration or data recomputes. Files are written to a
temporary name in the same folder and renamed (`os.replace`, atomic on POSIX): a task killed mid-write
leaves no partial result, and a task that runs twice (a worker died after writing) writes the same
bytes under the same name, so nothing is duplicated. A worker killed (SIGKILL) while writing cannot remove
its temporary file; once every task of a run has finished, `sweep_partial` removes what such writes left.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

#: Bumped whenever a change of the code changes results, so old task files are not reused.
CODE_VERSION = "gt_ident.fleet/1"


def task_key(kind: str, content: str, config: dict) -> str:
    doc = json.dumps({"v": CODE_VERSION, "kind": kind, "content": content, "config": config}, sort_keys=True,
                     default=str)
    return hashlib.sha256(doc.encode()).hexdigest()[:32]


def task_path(out: str | Path, key: str) -> Path:
    return Path(out) / "tasks" / f"{key}.parquet"


def write_atomic(path: Path, write) -> None:
    """``write(tmp_path)`` then rename onto ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def sweep_partial(folder: str | Path) -> list[Path]:
    """Remove the temporary files `write_atomic` left in ``folder`` (a writer killed mid-write); returns them.
    Only for a folder no task writes to any more."""
    left = sorted(Path(folder).glob(".*.tmp")) if Path(folder).is_dir() else []
    for p in left:
        p.unlink(missing_ok=True)
    return left


def save_rows(path: Path, rows: list[dict], schema) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pylist(rows, schema=schema)
    write_atomic(path, lambda tmp: pq.write_table(table, tmp))


def load_rows(path: Path, schema) -> list[dict] | None:
    """The rows of a finished task, or None if there is none (or it is unreadable: recompute)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not path.is_file():
        return None
    try:
        table = pq.read_table(path)
        if not table.schema.equals(schema):
            return None
        return table.to_pylist()
    except (pa.ArrowException, OSError):
        return None
