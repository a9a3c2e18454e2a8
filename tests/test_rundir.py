"""Run directories (fault matrix, trainer): checkpoints verified against the content hash
written at save with a fallback to the previous sound one, metrics rows after a resume, and
one trainer at a time."""

import json
import shutil
import warnings

import numpy as np
import pytest

from tars3d_mjx import export, rundir, training


def _flip_a_bit(run_dir, step):
  root = run_dir / rundir.CHECKPOINT_DIR / f"{step:012d}"
  victim = max(
    (p for p in root.rglob("*") if p.is_file() and p.name != rundir.COMPLETE_MARKER), key=lambda p: p.stat().st_size
  )
  data = bytearray(victim.read_bytes())
  data[len(data) // 2] ^= 0x10
  victim.write_bytes(bytes(data))


def test_a_corrupt_latest_checkpoint_falls_back_to_the_previous_one(tiny_roll_run, tmp_path):
  run_dir = tmp_path / "run"
  shutil.copytree(tiny_roll_run, run_dir)
  steps = rundir.checkpoint_steps(run_dir)
  marker = json.loads((run_dir / rundir.CHECKPOINT_DIR / f"{steps[-1]:012d}" / rundir.COMPLETE_MARKER).read_text())
  assert marker["sha256"] == rundir.checkpoint_checksum(run_dir, steps[-1])
  _flip_a_bit(run_dir, steps[-1])
  with pytest.raises(rundir.CorruptCheckpoint, match=f"checkpoint {steps[-1]} .* is corrupt"):
    rundir.verify_checkpoint(run_dir, steps[-1])
  with pytest.warns(UserWarning, match=f"corrupt.*using the checkpoint at step {steps[-2]} instead"):
    step, _ = rundir.load_checkpoint_tree(run_dir)
  assert step == steps[-2]
  with pytest.raises(rundir.CorruptCheckpoint, match=f"checkpoint {steps[-1]} .* cannot be used"):
    rundir.load_checkpoint_tree(run_dir, steps[-1])
  # The exporter takes the sound one, and records the checksum of what it exported.
  with pytest.warns(UserWarning, match="corrupt"):
    path = export.export(run_dir, tmp_path / "policy.npz")
  assert str(np.load(path)["source_checksum"]) == rundir.checkpoint_checksum(run_dir, steps[-2])
  for step in steps[:-1]:
    _flip_a_bit(run_dir, step)
  with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    with pytest.raises(rundir.CorruptCheckpoint, match="no sound checkpoint"):
      rundir.load_checkpoint_tree(run_dir)


def test_metrics_rows_after_the_resumed_checkpoint_are_dropped(tmp_path):
  rows = [{"step": s, "x": s} for s in (0, 160, 320, 480)]
  text = "".join(json.dumps(r) + "\n" for r in rows) + '{"step": 6'  # a row cut short by a kill
  (tmp_path / rundir.METRICS_FILE).write_text(text)
  assert rundir.truncate_metrics(tmp_path, 160) == 3
  kept = [json.loads(line) for line in (tmp_path / rundir.METRICS_FILE).read_text().splitlines()]
  assert [r["step"] for r in kept] == [0, 160]


def test_one_trainer_at_a_time(tmp_path, tiny_roll_run):
  run_dir = tmp_path / "run"
  shutil.copytree(tiny_roll_run, run_dir)
  with rundir.RunLock(run_dir):
    with pytest.raises(rundir.RunLocked, match=r"being written by another trainer \(pid \d+\)"):
      with rundir.RunLock(run_dir):
        pass
    with pytest.raises(rundir.RunLocked):
      training.train("roll", run_dir, resume=True, progress=False)
  # Released: the (finished) run resumes to nothing to do.
  assert training.train("roll", run_dir, resume=True, progress=False)["step"] == rundir.checkpoint_steps(run_dir)[-1]


def test_a_failed_start_leaves_no_run_directory(tmp_path):
  with pytest.raises(FileNotFoundError):
    training.train("roll", tmp_path / "absent", resume=True, progress=False)
  assert not (tmp_path / "absent").exists()


def test_non_finite_training_is_named_before_a_checkpoint():
  params = {"policy": {"w": np.ones(3)}}
  training.check_finite(10, {"training/policy_loss": 0.5, "eval/episode_reward": 1.0}, params)
  with pytest.raises(training.NonFiniteTraining, match=r"training/policy_loss is nan at step 10"):
    training.check_finite(10, {"training/policy_loss": float("nan")}, params)
  with pytest.raises(training.NonFiniteTraining, match=r"eval/episode_reward/alive is inf"):
    training.check_finite(10, {"eval/episode_reward/alive": float("inf")}, params)
  with pytest.raises(training.NonFiniteTraining, match=r"parameter \['policy'\]\['w'\] is non-finite"):
    training.check_finite(10, {}, {"policy": {"w": np.array([1.0, np.nan])}})


def test_a_kill_during_a_checkpoint_write_and_a_metrics_write_resumes_with_one_row_per_step(tiny_roll_run, tmp_path):
  """What a kill -9 leaves mid-write: the latest checkpoint's files without its COMPLETE marker
  (Orbax finished, the marker not yet written), an Orbax temporary folder of the next one, and a
  metrics row cut short. The run resumes from the checkpoint before, and its metrics end with
  one row per evaluation."""
  run_dir = tmp_path / "run"
  shutil.copytree(tiny_roll_run, run_dir)
  steps = rundir.checkpoint_steps(run_dir)
  latest = run_dir / rundir.CHECKPOINT_DIR / f"{steps[-1]:012d}"
  (latest / rundir.COMPLETE_MARKER).unlink()
  partial = run_dir / rundir.CHECKPOINT_DIR / f"{steps[-1] + 160:012d}.orbax-checkpoint-tmp-1765900000"
  shutil.copytree(latest, partial)
  next(p for p in partial.rglob("*") if p.is_file()).write_bytes(b"\x00" * 7)
  with open(run_dir / rundir.METRICS_FILE, "a") as f:
    f.write('{"step": %d, "eval/episode_rew' % (steps[-1] + 160))
  assert rundir.checkpoint_steps(run_dir) == steps[:-1]
  summary = training.train("roll", run_dir, resume=True, progress=False)
  assert summary["resumed_from"][0] == steps[-2]
  assert rundir.checkpoint_steps(run_dir)[-1] == steps[-1]
  rows = [json.loads(line) for line in (run_dir / rundir.METRICS_FILE).read_text().splitlines()]
  evals = [r["step"] for r in rows if "eval/episode_reward" in r]
  assert evals == sorted(set(evals)) and evals[-1] == steps[-1]
