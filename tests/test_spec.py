"""The TaskSpec: built by the env, written by export, read back by the runtime's Policy."""

import dataclasses

from conftest import compiled
import numpy as np
import pytest

from tars3d_mjx import constants as c
from tars3d_mjx import export, rundir
from tars3d_mjx.runtime import Policy
from tars3d_mjx.spec import FIELDS, TaskSpec


def _same(a: TaskSpec, b: TaskSpec) -> None:
  for f in FIELDS:
    x, y = getattr(a, f), getattr(b, f)
    assert np.array_equal(np.asarray(x), np.asarray(y)), (f, x, y)


def test_roll_spec_holds_the_roll_prior():
  env, _, _ = compiled("roll")
  spec = env.task_spec
  assert spec.up_kind == "axle" and spec.joint_names == c.ACTUATED_JOINTS
  assert spec.locked_mask.tolist() == [True, False, True, False, False, False, False]
  assert np.allclose(spec.locked_value[[0, 2]], c.ROLL_OUTER_HIP_RAD)
  assert spec.control_dt_s == c.CONTROL_DT_S
  assert np.allclose(spec.max_step[:3], c.SERVO_NO_LOAD_SPEED_RAD_S * c.CONTROL_DT_S)
  _same(TaskSpec.from_arrays(spec.to_arrays()), spec)


def test_a_bad_up_kind_is_named():
  env, _, _ = compiled("walk")
  with pytest.raises(ValueError, match=r"up_kind 'wheel'; valid: legs, axle"):
    dataclasses.replace(env.task_spec, up_kind="wheel")


def test_export_writes_the_spec_the_runtime_reads(tiny_roll_run, tmp_path):
  path = export.export(tiny_roll_run, tmp_path / "policy.npz")
  policy = Policy.load(path)
  env = rundir.env_from_run(rundir.read_run_config(tiny_roll_run))
  _same(policy.spec, env.task_spec)
  step = rundir.checkpoint_steps(tiny_roll_run)[-1]
  assert policy.source_checksum == rundir.checkpoint_checksum(tiny_roll_run, step)
  obs = np.zeros((3, env.observation_size), np.float32)
  assert policy.action(obs).shape == (3, env.action_size)
