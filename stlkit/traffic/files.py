"""Writing files so that nothing is lost: a file is written beside its place and renamed onto it.

A reader (or a process killed half-way) sees either the old file or the whole new one, never a
half-written one: the rename is atomic on one file system.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from stlkit.errors import UsageError

__all__ = ["replacing", "write_text", "check_output"]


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


def check_output(path: str, option: str, suffixes: tuple[str, ...] | None = None) -> None:
    """Refuse an output path before any work: a missing folder, a folder given as the file, or a
    format the writer does not know."""
    out = Path(path)
    if out.is_dir():
        raise UsageError(f"{option} {path}: a folder; give a file name")
    if not out.parent.is_dir():
        raise UsageError(f"{option} {path}: the folder {str(out.parent)!r} does not exist")
    if suffixes and out.suffix.lower() not in suffixes:
        raise UsageError(f"{option} {path}: expected a file ending in {', '.join(suffixes)}")
