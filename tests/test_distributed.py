"""The multi-host path: two local CPU processes join through `training.maybe_init_distributed`
(the TARS3D_* variables `tars3d train` reads) and reduce across hosts with psum."""

import json
import os
import socket
import subprocess
import sys

import pytest

SCRIPT = r"""
import json
import jax, jax.numpy as jnp
from tars3d_mjx import training
assert training.maybe_init_distributed()
f = jax.pmap(lambda x: jax.lax.psum(x, "hosts"), axis_name="hosts")
total = f(jnp.full((jax.local_device_count(),), 1.0 + jax.process_index()))
print(json.dumps({"index": jax.process_index(), "count": jax.process_count(),
                  "devices": jax.device_count(), "psum": float(total[0])}))
"""


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def test_two_processes_join_and_reduce():
  port = _free_port()
  procs = []
  for i in range(2):
    env = dict(os.environ, TARS3D_COORDINATOR=f"localhost:{port}", TARS3D_NUM_PROCESSES="2",
               TARS3D_PROCESS_ID=str(i), JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    procs.append(subprocess.Popen([sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True))
  outs = [p.communicate(timeout=180) for p in procs]
  for p, (out, err) in zip(procs, outs):
    assert p.returncode == 0, err[-2000:]
  results = sorted((json.loads(out.strip().splitlines()[-1]) for out, _ in outs), key=lambda r: r["index"])
  assert [r["index"] for r in results] == [0, 1]
  assert all(r["count"] == 2 and r["devices"] == 2 for r in results)
  assert all(r["psum"] == 3.0 for r in results)  # 1 (host 0) + 2 (host 1), seen on both hosts


def test_partial_distributed_settings_are_named(monkeypatch):
  from tars3d_mjx import training
  monkeypatch.setenv("TARS3D_COORDINATOR", "localhost:1")
  monkeypatch.delenv("TARS3D_NUM_PROCESSES", raising=False)
  monkeypatch.setenv("TARS3D_PROCESS_ID", "0")
  with pytest.raises(ValueError, match="TARS3D_NUM_PROCESSES and TARS3D_PROCESS_ID"):
    training.maybe_init_distributed()
