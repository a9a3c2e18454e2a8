"""Atomic file writes: a crash or kill never leaves a half-written file under the final name."""

from __future__ import annotations

import os
import pathlib
import tempfile


def atomic_write_bytes(path, data: bytes) -> None:
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
  try:
    with os.fdopen(fd, "wb") as f:
      f.write(data)
      f.flush()
      os.fsync(f.fileno())
    os.replace(tmp, path)
  except BaseException:
    pathlib.Path(tmp).unlink(missing_ok=True)
    raise


def atomic_write_text(path, text: str) -> None:
  atomic_write_bytes(path, text.encode())
