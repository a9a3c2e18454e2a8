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


def atomic_save_figure(fig, path, dpi: int = 120) -> None:
  """A matplotlib figure as a PNG of 256 palette colours (plots use few; the file is about 2.5x
  smaller than matplotlib's RGBA), written atomically; the figure is closed."""
  import io

  import matplotlib.pyplot as plt
  from PIL import Image

  buf = io.BytesIO()
  fig.savefig(buf, format="png", dpi=dpi)
  plt.close(fig)
  buf.seek(0)
  image = Image.open(buf).convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
  out = io.BytesIO()
  image.save(out, format="png", optimize=True)
  atomic_write_bytes(path, out.getvalue())


def write_report(report: dict, json_path=None, markdown_path=None, to_markdown=None) -> None:
  """`report` as indented JSON at `json_path` and `to_markdown(report)` at `markdown_path`, each
  written atomically where its path is given."""
  import json

  if json_path:
    atomic_write_text(json_path, json.dumps(report, indent=2))
  if markdown_path:
    atomic_write_text(markdown_path, to_markdown(report))
