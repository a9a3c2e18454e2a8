"""The repository's own promises: the results page matches its JSON, the package's modules talk
through public interfaces, project files speak of the project, and the clone stays small."""

import pathlib
import re
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_results_page_readme_and_model_cards_match_their_json():
  out = subprocess.run(
    [sys.executable, str(REPO / "benchmarks" / "results.py"), "--check"], capture_output=True, text=True
  )
  assert out.returncode == 0, out.stderr


def test_results_check_fails_on_a_figure_edited_by_hand(tmp_path, monkeypatch):
  import importlib.util

  spec = importlib.util.spec_from_file_location("results", REPO / "benchmarks" / "results.py")
  results = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(results)
  page = tmp_path / "RESULTS.md"
  page.write_text(results.RESULTS_MD.read_text().replace("0.725 m/s", "0.925 m/s"))
  monkeypatch.setattr(results, "RESULTS_MD", page)
  assert results.main(["--check"]) == 1


def test_the_slowest_compilations_are_named_by_what_they_compile():
  import importlib.util

  spec = importlib.util.spec_from_file_location("results", REPO / "benchmarks" / "results.py")
  results = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(results)
  slowest = [
    {"program": "jit(generate_eval_unroll)", "s": 45.4, "phase": "epoch 0"},
    {"program": "jit(_fun)", "s": 37.5, "phase": "epoch 0"},
    {"program": "jit(_fun)", "s": 15.0, "phase": "startup 0"},
    {"program": "jit(draw_fields)", "s": 1.5, "phase": "startup 0"},
  ]
  assert results._slowest_cell(slowest) == "45 s evaluation, 38 s training epoch, 15 s reset"
  assert results._slowest_cell(slowest[3:] + [{"program": "jit(f)", "s": 1.0, "phase": "running"}]) == (
    "2 s randomization draws, 1 s jit(f)"
  )
  assert results._slowest_cell([]) == "not recorded"
  # The reset compiled beside the start-up (compat.first_reset_beside): named by its thread where the
  # record has threads, else the smaller of the first epoch's two pmapped programs.
  beside = [
    {"program": "jit(generate_eval_unroll)", "s": 42.8, "phase": "epoch 0", "thread": "tars3d-evaluation"},
    {"program": "jit(_fun)", "s": 21.3, "phase": "epoch 0", "thread": "tars3d-first-reset"},
    {"program": "jit(_fun)", "s": 20.1, "phase": "epoch 0", "thread": "MainThread"},
  ]
  assert results._slowest_cell(beside) == "43 s evaluation, 21 s reset, 20 s training epoch"
  unthreaded = [{k: v for k, v in r.items() if k != "thread"} for r in beside]
  assert results._slowest_cell(unthreaded) == "43 s evaluation, 21 s training epoch, 20 s reset"


# `name._attr` where name is not self / cls: a read of another object's private attribute. The one
# allowed place is compat.py, whose hooks into Brax's private functions check Brax's version.
PRIVATE_READ = re.compile(r"(?<![\w.])(?!self\b|cls\b)([A-Za-z_]\w*)\._[a-z]\w*")


def test_no_module_reads_another_modules_private_attributes():
  offenders = []
  for path in sorted((REPO / "tars3d_mjx").rglob("*.py")):
    if path.name == "compat.py":
      continue
    for number, line in enumerate(path.read_text().splitlines(), 1):
      code = line.split("#", 1)[0]
      if PRIVATE_READ.search(code):
        offenders.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
  assert not offenders, "\n".join(offenders)


def test_the_private_read_pattern_finds_what_it_should():
  assert PRIVATE_READ.search("x = env._axle_site")
  assert PRIVATE_READ.search("b._sdk.COMM_SUCCESS")
  assert not PRIVATE_READ.search("self._axle_site = 3")
  assert not PRIVATE_READ.search("cls._registry")
  assert not PRIVATE_READ.search("env.axle_site_id")


DIARY = re.compile(r"\b[Ss]ession \d+|lent (GPU )?machine|device time|no device machine|travelling wheels|GPU tries")


def test_project_files_speak_of_the_project():
  files = subprocess.run(
    ["git", "ls-files", "*.md", "*.py", "*.sh", "*.toml"], cwd=REPO, capture_output=True, text=True, check=True
  ).stdout.split()
  found = [f for f in files if DIARY.search((REPO / f).read_text(errors="replace")) and f != "tests/test_results.py"]
  assert not found, found


def test_the_tracked_tree_is_small_and_holds_no_checkpoints():
  files = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout.split()
  present = [REPO / f for f in files if (REPO / f).is_file()]
  # The shipped policies (about 0.5 MB each), the results' JSON and figures; no run directories.
  assert sum(p.stat().st_size for p in present) < 8e6
  assert not [f for f in files if "/checkpoints/" in f or f.startswith("checkpoints/")]
