#!/usr/bin/env bash
# Several `tars3d train` runs side by side on ONE GPU (2048 envs leave an H100 under-used), each
# stopped after TRAIN_S seconds of wall time (compilation included); then each run's latest
# complete checkpoint is evaluated (10 s episodes), exported and filmed.
# Usage (on the GPU machine, after the wheel install): bash benchmarks/gpu/train_concurrent.sh \
#   NAME "TASK ARGS..." [NAME "TASK ARGS..." ...]
# Env: TRAIN_S (default 430), EVAL_S (default 120), OUT (results folder).
set -u
TRAIN_S=${TRAIN_S:-430}; EVAL_S=${EVAL_S:-120}; OUT=${OUT:-out}
mkdir -p "$OUT" runs
n=$(( $# / 2 ))
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $n, 2))")
T0=$(date +%s.%N)
names=()
while [ $# -ge 2 ]; do
  name=$1; args=$2; shift 2; names+=("$name")
  ( echo "launch $(date -u +%FT%TZ) t0=$T0"; timeout "$TRAIN_S" python3 -m tars3d_mjx.cli train --out runs/$name $args
    echo "train exit $?" ) > "$OUT/$name.train.log" 2>&1 &
done
wait
for name in "${names[@]}"; do
  video="--video $OUT/$name.gif"  # no ffmpeg there: GIF. Every task: a replay showed a "walk" run rolling
  ( timeout "$EVAL_S" python3 -m tars3d_mjx.cli eval runs/$name --episodes 32 --json runs/$name/eval.json $video
    timeout 60 python3 -m tars3d_mjx.cli export runs/$name -o runs/$name/policy.npz ) > "$OUT/$name.eval.log" 2>&1 &
done
wait
python3 - "$T0" "${names[@]}" <<'PY'
import json, pathlib, sys
t0 = float(sys.argv[1])
for name in sys.argv[2:]:
  run = pathlib.Path("runs") / name
  ckpts = sorted(p for p in (run / "checkpoints").glob("*/COMPLETE"))
  last = json.loads(ckpts[-1].read_text()) if ckpts else {}
  ev = json.loads((run / "eval.json").read_text()) if (run / "eval.json").is_file() else {}
  line = {"run": name, "last_step": last.get("step"), "ckpt_wall_s": round(last["time"] - t0, 1) if last else None,
          "lr": last.get("learning_rate"), **{k: ev.get(k) for k in ("forward_speed_m_s", "fall_rate", "cost_of_transport", "heading_drift_deg")}}
  print(json.dumps(line))
  for old in ckpts[:-1]:  # keep only the latest checkpoint in what comes back
    import shutil; shutil.rmtree(old.parent)
PY
tar czf "$OUT/runs.tar.gz" runs
# At most 8 files come back from the GPU machine: the logs travel as one file.
for f in "$OUT"/*.log; do echo "== $(basename "$f")"; tail -c 4000 "$f"; done > "$OUT/logs.txt" && rm -f "$OUT"/*.log
