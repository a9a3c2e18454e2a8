"""The fault matrix: each known way to feed the runtime or the trainer something unsafe or
broken, probed by its test, with the outcome of this checkout's run of those tests.

Each row names a defect (the robustness issue's numbering), the probe and the tests that make
it; the script runs those tests (pytest, JUnit XML) and writes what happened to each row:
`refused` (the bad input is rejected with a clear error), `survived` (the run goes on or ends in
the safe state, nothing lost), or `failed` where a test of the row fails. Defects without a
probe yet are listed as `still accepted`.

Usage: python benchmarks/fault_matrix.py [--json benchmarks/results/fault_matrix.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

REPO = pathlib.Path(__file__).resolve().parents[1]

# (defect, probe, outcome when its tests pass, tests as "file::name" prefixes)
ROWS = [
  (
    1,
    "policy file with widened or NaN limits, a rate limit of 100, a 50 Hz period",
    "refused",
    ["test_runtime_loop.py::test_policy_files_the_robot_refuses"],
  ),
  (
    1,
    "safety layer fed NaN/inf/1e308 targets and a non-finite last safe target",
    "survived",
    ["test_runtime_loop.py::test_safety_is_total", "test_runtime_loop.py::test_safety_refuses_limits"],
  ),
  (2, "an exception inside `tars3d run`'s loop", "survived", ["test_runtime_loop.py::test_an_exception_in_the_loop"]),
  (
    2,
    "SIGINT and SIGTERM to a `tars3d run` subprocess (sim backend)",
    "survived",
    ["test_runtime_loop.py::test_a_signal_stops"],
  ),
  (
    2,
    "a persistent bus fault under `--safe-state hold`",
    "survived",
    ["test_runtime_loop.py::test_a_lasting_fault_escalates"],
  ),
  (2, "a servo missing from the bus during set-up", "survived", ["test_dynamixel.py::test_a_set_up_that_fails_midway"]),
  (
    3,
    "kill -9 inside a checkpoint write, then inside a metrics row, then resume: one row per evaluation, true steps",
    "survived",
    ["test_training.py::test_kill_resume", "test_rundir.py::test_metrics_rows_after"],
  ),
  (4, "a one-bit flip in the latest checkpoint", "survived", ["test_rundir.py::test_a_corrupt_latest_checkpoint"]),
  (5, "a second trainer on a run directory in use", "refused", ["test_rundir.py::test_one_trainer_at_a_time"]),
  (
    6,
    "--set reward.scales.alive=nan, --timesteps 0, --resume with --task/--size",
    "refused",
    ["test_cli.py::test_user_mistakes_end_in_one_line", "test_config.py::test_non_finite_numbers_are_refused"],
  ),
  (6, "a non-finite loss, reward term or parameter", "refused", ["test_rundir.py::test_non_finite_training"]),
  (
    7,
    "truncated, missing, wrong-layer-count and non-finite-weight policy files",
    "refused",
    ["test_runtime_loop.py::test_truncated_and_missing", "test_runtime_loop.py::test_policy_files_the_robot_refuses"],
  ),
  (
    8,
    "robot.json: direction 0 or 2, duplicate IDs, ID 300, huge offsets, string baud rate",
    "refused",
    ["test_dynamixel.py::test_robot_config_refuses", "test_dynamixel.py::test_robot_config_errors"],
  ),
  (
    9,
    "TARS3D_COORDINATOR=localhost:PORT: the coordinator's listening address",
    "refused",
    ["test_distributed.py::test_two_processes_join_and_reduce"],
  ),
  (
    10,
    "emulated servo: latched hardware error, lost instruction packets, disconnects, bus watchdog",
    "survived",
    [
      "test_dynamixel.py::test_a_hardware_error_latches",
      "test_dynamixel.py::test_the_watchdog_stops",
      "test_dynamixel.py::test_a_disconnect_ends",
      "test_dynamixel.py::test_low_voltage_and_heat",
    ],
  ),
  (
    11,
    "robot.json IMU settings: a mirrored mounting, a BNO055 without a port, an unknown IMU, a servo's ID",
    "refused",
    ["test_bringup.py::test_imu_settings_are_checked"],
  ),
  (
    11,
    "a BNO055 that is not one, that does not answer, or that drops a request",
    "refused",
    ["test_bringup.py::test_the_bno055"],
  ),
]


def run_tests(files: list[str]) -> dict[str, str]:
  """Test id -> 'passed' / 'failed' / 'skipped' for every test in `files`."""
  if not files:
    return {}  # pytest given no file would run the whole suite
  with tempfile.TemporaryDirectory() as tmp:
    xml = pathlib.Path(tmp) / "junit.xml"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}"]
    subprocess.run(cmd + [f"tests/{f}" for f in files], cwd=REPO, check=False)
    outcomes = {}
    for case in ET.parse(xml).getroot().iter("testcase"):
      name = f"{case.get('classname').rsplit('.', 1)[-1]}.py::{case.get('name')}"
      failed = case.find("failure") is not None or case.find("error") is not None
      outcomes[name] = "failed" if failed else "skipped" if case.find("skipped") is not None else "passed"
  return outcomes


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--json")
  parser.add_argument(
    "--only", type=int, nargs="*", help="rerun only these defects' rows, kept with the others of --json"
  )
  args = parser.parse_args(argv)
  selected = [r for r in ROWS if not args.only or r[0] in args.only]
  files = sorted({t.split("::")[0] for *_, tests in selected for t in tests})
  outcomes = run_tests(files)
  kept = []
  if args.only and args.json and pathlib.Path(args.json).is_file():
    kept = [r for r in json.loads(pathlib.Path(args.json).read_text())["rows"] if r["defect"] not in args.only]
  rows = list(kept)
  for defect, probe, outcome, tests in selected:
    ran = {name: o for name, o in outcomes.items() if any(name.startswith(t) for t in tests)}
    if tests and (not ran or any(o != "passed" for o in ran.values())):
      outcome = "failed"
    rows.append({"defect": defect, "probe": probe, "outcome": outcome, "tests": sorted(ran)})
  rows.sort(key=lambda r: r["defect"])
  print("| defect | probe | outcome | tests |\n| ---: | --- | --- | ---: |")
  for r in rows:
    print(f"| {r['defect']} | {r['probe']} | {r['outcome']} | {len(r['tests'])} |")
  if args.json:
    sys.path.insert(0, str(REPO))
    from tars3d_mjx.io import atomic_write_text

    record = {"date": datetime.date.today().isoformat(), "command": "python benchmarks/fault_matrix.py", "rows": rows}
    atomic_write_text(args.json, json.dumps(record, indent=2))


if __name__ == "__main__":
  main()
