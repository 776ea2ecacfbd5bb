"""Writing files so that nothing is lost: a file is written beside its place and renamed onto it.

A reader (or a process killed half-way) sees either the old file or the whole new one, never a
half-written one: the rename is atomic on one file system.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

__all__ = ["replacing", "write_text"]


@contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path` (with the same suffix, so writers that go by the extension
    still work); renamed onto `path` when the block ends, removed when it raises."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text(path: str | Path, text: str) -> None:
    """`Path.write_text`, atomically."""
    with replacing(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
