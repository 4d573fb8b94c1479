"""Files written whole or not at all: into a temporary file beside the target, then ``os.replace`` onto it.

An interruption (Ctrl-C, a killed job, a full disk) during a write leaves the previous file as it was, never a
cut-off one that no longer loads. ``os.replace`` is atomic on POSIX and Windows when both paths are on one file
system, which a sibling temporary file guarantees.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["replacing", "save_model", "write_csv", "write_json", "write_text"]


@contextmanager
def replacing(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """Yields a temporary path beside ``path`` (ending in ``suffix``, for writers that add their own extension)
    to write; on success it replaces ``path``, on any error it is removed and ``path`` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Writes ``text`` to ``path`` atomically."""
    with replacing(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_csv(path: str | os.PathLike, fields: Sequence[str], rows: Iterable[dict[str, Any]]) -> Path:
    """Writes a CSV with header ``fields`` and ``rows`` (dicts; missing keys empty) to ``path`` atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, list(fields), extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return write_text(path, buf.getvalue())


def write_json(path: str | os.PathLike, data: Any) -> Path:
    """Writes ``data`` as indented JSON to ``path`` atomically."""
    return write_text(path, json.dumps(data, indent=2) + "\n")


def save_model(model: Any, path: str | os.PathLike) -> Path:
    """Saves a Stable-Baselines3 model to ``path`` (``.zip`` added if missing) atomically; returns the path."""
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    with replacing(path, ".zip") as tmp:
        model.save(tmp)
    return path
