"""The multi-host path: two local CPU processes join through `training.maybe_init_distributed`
(the TARS3D_* variables `tars3d train` reads), reduce across hosts with psum, and build the env
on their own devices; checkpoints are written by one process without cross-process barriers.
A full two-process `tars3d train` (README, Multi-device) takes minutes on 2 cores, so CI runs
only these parts of it."""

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
# MJX's default device is jax.devices()[0], process 0's: process 1 could not use such a model.
import tars3d_mjx
env = tars3d_mjx.make_env("roll")
local = all(x.devices() == {jax.local_devices()[0]} for x in jax.tree_util.tree_leaves(env.mjx_model)
            if isinstance(x, jax.Array))
# The coordinator (process 0) listens on the address given, not on every interface.
import os
port = int(os.environ["TARS3D_COORDINATOR"].rsplit(":", 1)[1])
listening = []
for table in ("/proc/net/tcp", "/proc/net/tcp6"):
  for line in open(table).read().splitlines()[1:]:
    local, state = line.split()[1], line.split()[3]
    address, hex_port = local.split(":")
    if state == "0A" and int(hex_port, 16) == port:
      listening.append(address)
print(json.dumps({"index": jax.process_index(), "count": jax.process_count(),
                  "devices": jax.device_count(), "psum": float(total[0]), "model_local": local,
                  "listening": listening}))
"""


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(("localhost", 0))
    return s.getsockname()[1]


def test_two_processes_join_and_reduce():
  port = _free_port()
  procs = []
  for i in range(2):
    env = dict(
      os.environ,
      TARS3D_COORDINATOR=f"localhost:{port}",
      TARS3D_NUM_PROCESSES="2",
      TARS3D_PROCESS_ID=str(i),
      JAX_PLATFORMS="cpu",
    )
    env.pop("XLA_FLAGS", None)
    procs.append(
      subprocess.Popen(
        [sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
      )
    )
  outs = [p.communicate(timeout=180) for p in procs]
  for p, (_, err) in zip(procs, outs):
    assert p.returncode == 0, err[-2000:]
  results = sorted((json.loads(out.strip().splitlines()[-1]) for out, _ in outs), key=lambda r: r["index"])
  assert [r["index"] for r in results] == [0, 1]
  assert all(r["count"] == 2 and r["devices"] == 2 for r in results)
  assert all(r["psum"] == 3.0 for r in results)  # 1 (host 0) + 2 (host 1), seen on both hosts
  assert all(r["model_local"] for r in results)
  # Bound to localhost only: no wildcard (all-zero) address listens on the port.
  assert results[0]["listening"] and not any(set(a) == {"0"} for a in results[0]["listening"])


def test_partial_distributed_settings_are_named(monkeypatch):
  from tars3d_mjx import training

  monkeypatch.setenv("TARS3D_COORDINATOR", "localhost:1")
  monkeypatch.delenv("TARS3D_NUM_PROCESSES", raising=False)
  monkeypatch.setenv("TARS3D_PROCESS_ID", "0")
  with pytest.raises(ValueError, match="TARS3D_NUM_PROCESSES and TARS3D_PROCESS_ID"):
    training.maybe_init_distributed()


def test_checkpointer_involves_only_this_process(tmp_path):
  # Orbax's default makes all processes meet at barriers in save(); only process 0 saves.
  import jax
  import numpy as np

  from tars3d_mjx import rundir

  ckpt = rundir.checkpointer()
  assert ckpt._multiprocessing_options.active_processes == {jax.process_index()}
  ckpt.save(tmp_path / "c", {"w": np.arange(3.0)})
  assert np.array_equal(ckpt.restore(tmp_path / "c")["w"], np.arange(3.0))
