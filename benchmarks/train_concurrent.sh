#!/usr/bin/env bash
# Several `tars3d train` runs side by side on ONE GPU (2048 envs leave an H100 under-used), each
# stopped after TRAIN_S seconds of wall time (compilation included); then each run's latest
# complete checkpoint is evaluated (10 s episodes), exported and filmed.
# Usage (on the GPU machine, after the wheel install): bash benchmarks/train_concurrent.sh \
#   NAME "TASK ARGS..." [NAME "TASK ARGS..." ...]
# A run's args may hold a second stage after " -- ": the run is stopped after TRAIN_S seconds and
# resumed with those args (`tars3d train --resume runs/NAME ARGS2`) for TRAIN2_S more, e.g.
#   walkF "--task walk -- --ppo discounting=0.99 --set reward.target_speed_m_s=0.25"
# A one-stage run gets TRAIN_S + TRAIN2_S seconds.
# Env: TRAIN_S (default 430), TRAIN2_S (default 0), EVAL_S (default 120), EPISODES (default 32), OUT (results folder).
set -u
TRAIN_S=${TRAIN_S:-430}; TRAIN2_S=${TRAIN2_S:-0}; EVAL_S=${EVAL_S:-120}; OUT=${OUT:-out}
mkdir -p "$OUT" runs
# Videos: MuJoCo's renderer needs an OpenGL context; on the card, EGL (libEGL.so.1, the GLVND
# loader, with the NVIDIA driver). The .gl/ debs, where present, carry the loader, unpacked here
# without root (dpkg -x). Without a loader the evaluation writes its metrics and no video; the
# training never needs one, so it runs without MUJOCO_GL.
GL=${MUJOCO_GL:-egl}
unset MUJOCO_GL
if [ "$GL" = egl ] && ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 ' && ls .gl/*.deb >/dev/null 2>&1; then
  for deb in .gl/*.deb; do dpkg -x "$deb" /tmp/gl; done
  export LD_LIBRARY_PATH=/tmp/gl/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
fi
if [ "$GL" != egl ] || ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1 ' || [ -e /tmp/gl/usr/lib/x86_64-linux-gnu/libEGL.so.1 ]; then
  VIDEO_GL=$GL
else
  VIDEO_GL=""; echo "no libEGL.so.1: evaluating without videos" >&2
fi
n=$(( $# / 2 ))
export XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $n, 2))")
T0=$(date +%s.%N)
names=()
while [ $# -ge 2 ]; do
  name=$1; args=$2; shift 2; names+=("$name")
  if [[ "$args" == *" -- "* ]]; then
    stage1=${args%% -- *}; stage2=${args#* -- }; t1=$TRAIN_S
  else
    stage1=$args; stage2=""; t1=$(( TRAIN_S + TRAIN2_S ))
  fi
  ( echo "launch $(date -u +%FT%TZ) t0=$T0"; timeout "$t1" python3 -m tars3d_mjx.cli train --out runs/$name $stage1
    echo "train exit $?"
    if [ -n "$stage2" ]; then
      echo "stage 2 $(date -u +%FT%TZ): --resume runs/$name $stage2"
      timeout "$TRAIN2_S" python3 -m tars3d_mjx.cli train --resume runs/$name $stage2
      echo "train exit $?"
    fi ) > "$OUT/$name.train.log" 2>&1 &
done
wait
for name in "${names[@]}"; do
  video=""  # a GIF of every task (no ffmpeg needed): a film shows a "walk" policy that rolls
  [ -n "$VIDEO_GL" ] && video="--video $OUT/$name.gif"
  ( [ -n "$VIDEO_GL" ] && export MUJOCO_GL=$VIDEO_GL
    timeout "$EVAL_S" python3 -m tars3d_mjx.cli eval runs/$name --episodes ${EPISODES:-32} --json runs/$name/eval.json $video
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
