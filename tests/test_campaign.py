"""benchmarks/gpu_campaign.sh: what it packs is kept in archives of at most 15 MiB each that unpack
to what was written."""

from __future__ import annotations

import os
import pathlib
import subprocess
import tarfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "gpu_campaign.sh"


def _pack(out: pathlib.Path) -> None:
  """Runs the campaign's `pack` function alone on the folder `out`."""
  subprocess.run(
    ["bash", "-c", f'source <(sed -n "/^pack() {{/,/^}}/p" {SCRIPT}); OUT={out}; pack'],
    check=True,
  )


def test_pack_splits_an_archive_over_the_return_limit_into_parts_that_join(tmp_path):
  out = tmp_path / "out"
  (out / "runs" / "a").mkdir(parents=True)
  (out / "catalogue").mkdir()
  big = os.urandom(20 * 1024 * 1024)  # incompressible: the archive stays over 15 MiB
  (out / "catalogue" / "big.bin").write_bytes(big)
  (out / "card.txt").write_text("card\n")
  (out / "runs" / "a" / "metrics.jsonl").write_text("{}\n")
  _pack(out)
  names = sorted(p.name for p in out.iterdir())
  assert names == ["results.tgz.part-aa", "results.tgz.part-ab", "runs.tgz"], names
  assert all(p.stat().st_size <= 15 * 1024 * 1024 for p in out.iterdir())
  joined = tmp_path / "results.tgz"
  joined.write_bytes(b"".join((out / n).read_bytes() for n in names[:2]))
  with tarfile.open(joined) as tar:
    tar.extractall(tmp_path / "back", filter="data")
  assert (tmp_path / "back" / "catalogue" / "big.bin").read_bytes() == big
  assert (tmp_path / "back" / "card.txt").read_text() == "card\n"


def test_pack_leaves_small_archives_whole(tmp_path):
  out = tmp_path / "out"
  out.mkdir()
  (out / "card.txt").write_text("card\n")
  _pack(out)
  assert sorted(p.name for p in out.iterdir()) == ["results.tgz"]
