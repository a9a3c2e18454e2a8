#!/usr/bin/env bash
# The GPU measurements of benchmarks/RESULTS.md that come from training runs, in order, each
# stage's results written under $OUT as it finishes (a time limit keeps the stages done).
# Usage (on the GPU machine, after the wheel install): STAGES="small roll" bash benchmarks/gpu_campaign.sh
# Stages:
#   small     the CPU default (--size small) with IsaacLab's progress and with the control-period
#             one, seeds 0-2, side by side on the card: evaluation speed per env step
#   roll      the default `tars3d train --task roll`, seeds $SEEDS one after another, each alone on
#             the card, each with an empty compilation cache; then seed 0 again with the cache warm
#   walk      the default `tars3d train --task walk`, seed 0, alone on the card, kept like the
#             robust stages' runs (runs/walk_s0)
#   startup   the default `tars3d train --task roll` for one epoch (STARTUP_STEPS, 5M env steps),
#             twice: with an empty compilation cache, then with the cache the first run filled;
#             each run's timing.json and metrics.jsonl (start-up = launch to the first epoch; the
#             starting policy's evaluation runs beside that epoch) as $OUT/startup_{cold,warm}_*;
#             STARTUP_S (150) seconds per run
#   compile_flags
#             the default `tars3d train --task roll` for two epochs (FLAGS_STEPS, 10M env steps), each
#             with its own empty compilation cache, once per line of COMPILE_FLAGS ("NAME|XLA_FLAGS";
#             every set runs without the package's own --xla_gpu_enable_triton_gemm=false; default:
#             base, XLA's own defaults; notriton, that flag; notriton_autotune1, that flag with XLA's
#             autotuner at level 1, which times each candidate without XLA's buffer checks); a set
#             XLA refuses is skipped, named on stderr: start-up
#             and the first epoch (compiling) beside the second (running), timing.json and
#             metrics.jsonl as $OUT/flags_NAME_*; FLAGS_S (120) seconds per run; COMPILE_LOG=1:
#             XLA's timers of each compilation's parts as $OUT/flags_NAME_compile_log.txt, per
#             program in $OUT/flags_NAME_compile_programs.{txt,json} (benchmarks/compile_log_summary.py)
#   reset_beside
#             the default `tars3d train --task roll` for two epochs (FLAGS_STEPS), the first reset of
#             the envs beside the start-up (the default) and before it (`--reset-first`), alternating,
#             RESET_REPEATS (2) times, each with its own empty compilation cache: the runs' timing and
#             evaluations in $OUT/reset_beside.json; FLAGS_S (120) seconds per run
#   ppo       benchmarks/ppo_throughput.py at 8192 envs: roll against Brax's MJX ant (PPO_TASKS: other
#             envs or variants, e.g. "roll roll:physics.max_contact_points=4"; PPO_ARGS: more of its
#             arguments, e.g. "--brax-wrappers-too"; PPO_S, 400 s)
#   step_profile
#             benchmarks/step_profile.py at 8192 envs, ant, roll and walk (STEP_PROFILE_ENVS; $STEP_PROFILE_S, 420 s):
#             a control step's physics, the env's extras and the training wrappers, and the flat
#             scene's physics on its MJCF as written. Timings: run it alone on the card
#   ppo_search
#             the default `tars3d train --task roll` once per line of PPO_VARIANTS ("NAME|KEY=VALUE ...",
#             PPO settings, e.g. "kl02|desired_kl=0.02", or `tars3d train` options after them, e.g.
#             "envs4096|--num-envs 4096"; default: the config, a
#             higher desired KL, twice the minibatches, twice the passes, half the unroll, less
#             entropy), each with the seeds SEARCH_SEEDS (10: not one of the roll stage's; each its own
#             empty compilation cache, as the roll stage's first runs), SEARCH_STEPS (30M) env
#             steps in epochs of about 5.08M steps, one after another alone on the card
#             (SEARCH_PARALLEL=1: all at once, each with SEARCH_MEM_FRACTION (0.11) of the card's
#             memory; seven trainings on one H100 ran six times slower in all than one): Brax's
#             evaluation after each epoch per env step (learning per sample) and the time to the
#             bar; SEARCH_S (150) seconds per variant
#   robust_roll, robust_walk
#             the default `tars3d train` (the full config: domain randomization) and the same with
#             `--set randomize.enabled=false`, seed 0; each run's config, metrics and last checkpoint
#             and its exported policy under $OUT/runs (for `tars3d robustness`)
#   randomized_roll, nominal_roll (likewise walk)
#             one of those two runs each, for sharing the card (PARALLEL=1); ROBUST_ARGS_roll
#             (ROBUST_ARGS_walk) more arguments of the randomized roll (walk) and of its finetune
#             stage, e.g. "--timesteps 80000000"
#   robustness_roll, robustness_walk
#             `tars3d robustness` of each of runs/TASK_{robust,finetune,nominal}_s0 that exists, at
#             once, into $OUT/robustness_TASK_{robust,finetune,nominal}.{json,txt}
#             (ROBUSTNESS_KINDS: other runs, e.g. "cruise055 cruise062" for runs/TASK_cruise055_s0, ...,
#             a kind that names its seed for that seed's run, e.g. cruise062_s1 for runs/TASK_cruise062_s1,
#             which the cruise stage trains; ROBUSTNESS_POLICIES: exported policies reported beside them,
#             e.g. policies/roll_robust.npz into $OUT/robustness_TASK_file_roll_robust.json)
#             (benchmarks/robustness_merge.py puts them side by side); beside the training stages
#             (PARALLEL=1) it first waits, up to ROBUSTNESS_WAIT_S (500) seconds, until those
#             stages have kept their runs; ROBUSTNESS_S (300) seconds for the report itself, its
#             runtime episodes in ROBUSTNESS_WORKERS (4) processes per report,
#             ROBUSTNESS_ARGS more arguments (e.g. "--episodes 8 --starts 1 --seconds 2")
#   finetune_roll, finetune_walk
#             the default (randomized) run started from the nominal run runs/TASK_nominal_s0
#             (`--init-from`: its policy, value and normaliser; FINETUNE_INIT=RUN|POLICY.npz
#             starts from another), seed 0 ($FINETUNE_S seconds, default ROBUST_S), kept like the
#             robust stages' runs as runs/TASK_finetune_s0
#   cruise_roll
#             the randomized roll from a trained one (CRUISE_INIT, default runs/roll_robust_s0;
#             CRUISE_INIT= from scratch) for CRUISE_STEPS (40M) env steps, once per cruise speed of
#             CRUISE_SPEEDS (default "0.55 0.62": reward.target_speed_m_s, progress paid up to it),
#             all at once on the card (CRUISE_PARALLEL=0: one after another, each alone), each with
#             CRUISE_SET more env overrides (default randomize.friction_power=3.0), kept like the
#             robust stages' runs as runs/${CRUISE_PREFIX}NNN_sSEED (default prefix roll_cruise:
#             0.55 -> roll_cruise055_s0; SEED: CRUISE_SEED, default 0); CRUISE_S seconds (default ROBUST_S)
#   terrain_bench
#             `tars3d bench` of terrain with each heightfield collider ($BENCH_VARIANTS) at 2048 and
#             8192 envs against Brax's MJX ant, then benchmarks/physics_profile.py of roll and
#             those at 2048: where a physics step's time goes. Timings: run it alone on the card
#   terrain   the default `tars3d train --task terrain`, seed 0 ($TERRAIN_S seconds), then
#             `tars3d terrain-transfer` of it beside the flat-ground roll runs of this campaign
#             (roll_s0, roll_nominal_s0, where they exist): 256 episodes at 0 to +-2 cm
#   catalogue benchmarks/catalogue.py: the walk and roll behaviour points and the roll's energy
#             front (docs/gaits.md), every point at once on the card; CATALOGUE_WALK_STEPS /
#             CATALOGUE_ROLL_STEPS env steps per point (30M / 20M), CATALOGUE_S seconds (540),
#             CATALOGUE_TASKS (default "walk roll": both sweeps at once; "walk" or "roll": one alone);
#             results and each point's latest checkpoint in $OUT/catalogue/catalogue.tgz; the sweeps
#             run in sweeps/catalogue, so the same command again (or with that folder put back from
#             the archive) resumes points a time limit stopped
#   transform the default `tars3d train --task transform --init-from policies/transform.npz` (the
#             shipped transform policy; TRANSFORM_INIT=policies/transform_distilled.npz starts from the
#             DAgger student of `tars3d distill`, policies/walk.npz from the walk, TRANSFORM_INIT= from
#             scratch), seed 0 ($TRANSFORM_S seconds); then
#             `tars3d eval` over 256 episodes (the walk -> roll -> walk -> roll schedule: falls,
#             transition times, speed per mode) with a GIF, and the exported policy through the
#             runtime `sim` backend on the same schedule
#   notebook  benchmarks/run_notebook.py: the whole Colab notebook, its wall time per section in
#             $OUT/notebook_times.json and the executed notebook beside it; a detached job that
#             NOTEBOOK_WAIT_S (540) seconds of each `STAGES=notebook` wait on until it ends
#             (NOTEBOOK_ARGS="--smoke": the smoke mode, e.g. on a CPU)
# Env: EXTRA (more `tars3d train` arguments of the robust stages, e.g. "--size tiny" for a smoke run;
#      NOMINAL_S=0 skips their nominal twins),
#      OUT (results folder), SEEDS (default "0 1 2"), ROLL_S / WALK_S / SMALL_S (time limits per run),
#      EVALS (evaluations of the roll stage's runs; default the config's: 9, one per epoch of 5.08M steps),
#      ROLL_ARGS (more `tars3d train` arguments of the roll stage's runs, e.g. "--num-envs 2048
#      --timesteps 50000000" with EVALS=6: the full config at the paper's env count),
#      WARM (default 1: the roll stage ends with a run on the warm cache),
#      PARALLEL (1: the stages run at once, sharing the card, each with MEM_FRACTION (default
#      0.3) of its memory; at 2048 envs one training leaves the card idle between its kernels),
#      RESUME (1: a run whose folder is already under runs/ with a checkpoint, e.g. one kept by an
#      earlier campaign and put back there, continues to its planned steps instead of starting over),
#      PACK (default 1: at the end, or when a time limit stops the campaign, the kept runs go into
#      $OUT/runs.tgz and every other result into $OUT/results.tgz, either split into PART_MB
#      (default 15) MiB parts when larger: `cat results.tgz.part-* | tar xz`).
set -u
OUT=${OUT:-out}; SEEDS=${SEEDS:-0 1 2}; EVALS=${EVALS:-}
ROLL_S=${ROLL_S:-200}; WALK_S=${WALK_S:-300}; SMALL_S=${SMALL_S:-300}
ROBUST_S=${ROBUST_S:-300}; NOMINAL_S=${NOMINAL_S:-240}; TRANSFORM_S=${TRANSFORM_S:-480}
mkdir -p "$OUT" runs
unset MUJOCO_GL
pack() {  # $OUT/runs -> $OUT/runs.tgz, everything else of $OUT -> $OUT/results.tgz, each in parts
  trap - EXIT TERM
  [ -d "$OUT/runs" ] && tar czf "$OUT/runs.tgz" -C "$OUT" runs && rm -rf "$OUT/runs"
  local rest
  rest=$(cd "$OUT" && find . -mindepth 1 -maxdepth 1 ! -name runs.tgz ! -name results.tgz)
  [ -n "$rest" ] && (cd "$OUT" && tar czf results.tgz $rest && rm -rf $rest)
  # An archive over PART_MB (default 15) MiB is kept in parts of that size (NAME.tgz.part-aa,
  # -ab, ...; `cat NAME.tgz.part-* | tar xz` joins them).
  local archive part_mb=${PART_MB:-15}
  for archive in "$OUT/runs.tgz" "$OUT/results.tgz"; do
    if [ -f "$archive" ] && [ "$(stat -c %s "$archive")" -gt $((part_mb * 1024 * 1024)) ]; then
      split -b "${part_mb}M" "$archive" "$archive.part-" && rm "$archive"
    fi
  done
  return 0
}
kill_tree() {  # PID: every process below PID, the deepest first
  local child
  for child in $(pgrep -P "$1"); do kill_tree "$child"; kill -TERM "$child" 2> /dev/null; done
}
if [ "${PACK:-1}" = 1 ]; then
  trap pack EXIT
  trap 'echo "stopped by a time limit: packing what is done" >&2; kill_tree $$; wait; sleep 2; exit 143' TERM
fi
# Every step's `timeout --foreground` keeps it in the campaign's process group: a time limit on the
# whole campaign (`timeout S bash benchmarks/gpu_campaign.sh`) stops the step too.
last_checkpoint() {  # RUN: the run's latest finished checkpoint folder (names are zero-padded), or nothing
  ls -d "$1"/checkpoints/[0-9]* 2> /dev/null | grep -v orbax-checkpoint-tmp | sort | tail -1
}
train() {  # NAME SECONDS ARGS...: one training run, its log in runs/NAME.log
  local name=$1 seconds=$2; shift 2
  if [ "${RESUME:-0}" = 1 ] && [ -n "$(last_checkpoint "runs/$name")" ]; then
    # A run already under runs/ continues from its last checkpoint with the settings it was
    # started with (ARGS would only repeat them).
    echo "$name: resuming from $(last_checkpoint "runs/$name")" >&2
    timeout --foreground "$seconds" python3 -m tars3d_mjx.cli train --resume "runs/$name" >> "runs/$name.log" 2>&1
  else
    rm -rf "runs/$name"
    timeout --foreground "$seconds" python3 -m tars3d_mjx.cli train --out "runs/$name" "$@" > "runs/$name.log" 2>&1
  fi
  echo "$name: train exit $?" >&2
}
keep() {  # RUN...: config, metrics, timing, the last checkpoint and the exported policy -> $OUT/runs
  for run in "$@"; do
    local name; name=$(basename "$run"); mkdir -p "$OUT/runs/$name/checkpoints"
    cp "$run"/*.json "$run"/*.jsonl "$OUT/runs/$name/" 2>/dev/null
    last=$(last_checkpoint "$run")
    [ -n "$last" ] && cp -r "$last" "$OUT/runs/$name/checkpoints/"
    python3 -m tars3d_mjx.cli export "$run" -o "$OUT/runs/$name/policy.npz" > /dev/null 2>&1 || echo "$name: no checkpoint to export" >&2
  done
}
randomized() {  # TASK: the default (randomized) run of TASK, seed 0, with ROBUST_ARGS_TASK more arguments
  local task=$1 more="ROBUST_ARGS_$1"
  TARS3D_COMPILE_CACHE=/tmp/cache_robust_$task train "${task}_robust_s0" "$ROBUST_S" --task "$task" --seed 0 ${EXTRA:-} ${!more:-}
  keep "runs/${task}_robust_s0"
}
nominal() {  # TASK: the same with the nominal env
  local task=$1
  TARS3D_COMPILE_CACHE=/tmp/cache_nominal_$task train "${task}_nominal_s0" "$NOMINAL_S" --task "$task" --seed 0 \
    --set randomize.enabled=false ${EXTRA:-}
  keep "runs/${task}_nominal_s0"
}
finetune() {  # TASK: the randomized run of TASK from a trained policy instead of from scratch
  local task=$1 init=${FINETUNE_INIT:-runs/${1}_nominal_s0}
  [ -e "$init" ] || { echo "finetune_$task: no $init to start from" >&2; return 1; }
  local more="ROBUST_ARGS_$1"
  TARS3D_COMPILE_CACHE=/tmp/cache_robust_$task train "${task}_finetune_s0" "${FINETUNE_S:-$ROBUST_S}" --task "$task" --seed 0 \
    --init-from "$init" ${EXTRA:-} ${!more:-}
  keep "runs/${task}_finetune_s0"
}
robust() {  # TASK: the randomized and (unless NOMINAL_S=0) the nominal run of TASK, one after the other
  local task=$1
  randomized "$task"
  summarise "robust_$task" "runs/${task}_robust_s0"
  [ "$NOMINAL_S" = 0 ] && return
  nominal "$task"
  summarise "robust_$task" "runs/${task}_robust_s0" "runs/${task}_nominal_s0"
}
gl_backend() {  # the first MUJOCO_GL with which MuJoCo makes a renderer, printed; fails if none does
  local gl
  for gl in egl osmesa; do
    MUJOCO_GL=$gl python3 -c "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8)" \
      > /dev/null 2>&1 && { echo "$gl"; return 0; }
  done
  return 1
}
summarise() {  # STAGE RUN...: eval rows of each run's metrics.jsonl -> $OUT/STAGE.json, logs -> $OUT/STAGE.logs.txt
  local stage=$1 speed=0.5; shift
  if [ "$1" = --speed ]; then speed=$2; shift 2; fi
  python3 benchmarks/campaign_summary.py --stage "$stage" --speed "$speed" --json "$OUT/$stage.json" "$@"
  for run in "$@"; do echo "== $run"; tail -c 3000 "$run.log"; done > "$OUT/$stage.logs.txt"
}
stage() {  # NAME: one stage
  local stage=$1
  local -a runs=()
  echo "== stage $stage $(date -u +%FT%TZ)" >&2
  case $stage in
    small)
      export XLA_PYTHON_CLIENT_MEM_FRACTION=0.14
      runs=()
      for dt in physics control; do
        for seed in 0 1 2; do
          train "small_${dt}_s$seed" "$SMALL_S" --task roll --size small --seed "$seed" --set reward.progress_dt=$dt &
          runs+=("runs/small_${dt}_s$seed")
        done
      done
      wait
      unset XLA_PYTHON_CLIENT_MEM_FRACTION
      summarise small --speed 0.3 "${runs[@]}" ;;
    roll)
      runs=()
      for seed in $SEEDS; do
        rm -rf "/tmp/cache_roll_s$seed"
        TARS3D_COMPILE_CACHE=/tmp/cache_roll_s$seed train "roll_s$seed" "$ROLL_S" --task roll --seed "$seed" ${EVALS:+--ppo num_evals=$EVALS} ${ROLL_ARGS:-}
        runs+=("runs/roll_s$seed")
        summarise roll "${runs[@]}"
      done
      if [ "${WARM:-1}" = 1 ]; then
        TARS3D_COMPILE_CACHE=/tmp/cache_roll_s0 train roll_s0_warm "$ROLL_S" --task roll --seed 0 ${EVALS:+--ppo num_evals=$EVALS} ${ROLL_ARGS:-}
        runs+=(runs/roll_s0_warm)
        summarise roll "${runs[@]}"
      fi ;;
    walk)
      TARS3D_COMPILE_CACHE=/tmp/cache_walk train walk_s0 "$WALK_S" --task walk --seed 0 --ppo num_evals=15
      keep runs/walk_s0
      summarise walk --speed 0.3 runs/walk_s0 ;;
    startup)
      rm -rf /tmp/cache_startup
      for cache in cold warm; do
        TARS3D_COMPILE_CACHE=/tmp/cache_startup train "startup_$cache" "${STARTUP_S:-150}" --task roll --seed 0 \
          --timesteps "${STARTUP_STEPS:-5000000}" --ppo num_evals=2 ${EXTRA:-}
        cp "runs/startup_$cache/timing.json" "$OUT/startup_${cache}_timing.json" 2> /dev/null
        cp "runs/startup_$cache/metrics.jsonl" "$OUT/startup_${cache}_metrics.jsonl" 2> /dev/null
      done ;;
    reset_beside)
      # The first reset beside the start-up (the default) against before it (`--reset-first`), the
      # default roll for two epochs, each run in a fresh process with its own empty compilation
      # cache, alternating, RESET_REPEATS (2) times.
      local i how
      for i in $(seq "${RESET_REPEATS:-2}"); do
        for how in beside first; do
          rm -rf "/tmp/cache_reset_${how}_$i"
          TARS3D_COMPILE_CACHE=/tmp/cache_reset_${how}_$i train "reset_${how}_$i" "${FLAGS_S:-120}" --task roll --seed 0 \
            --timesteps "${FLAGS_STEPS:-10000000}" --ppo num_evals=3 $([ "$how" = first ] && echo --reset-first) ${EXTRA:-}
          runs+=("runs/reset_${how}_$i")
          summarise reset_beside "${runs[@]}"
        done
      done ;;
    compile_flags)
      local name flags
      while IFS='|' read -r name flags; do
        [ -n "$name" ] || continue
        rm -rf "/tmp/cache_flags_$name"
        # XLA stops the process at a flag it does not know: a one-line program finds that first.
        if ! XLA_FLAGS=$flags TARS3D_FAST_GPU_COMPILE=0 timeout --foreground 120 python3 -c "import jax; jax.numpy.zeros(1).block_until_ready()" \
          > "$OUT/flags_${name}_check.txt" 2>&1; then
          echo "flags_$name: XLA refuses '$flags': $(grep -m1 -o 'Unknown flag.*' "$OUT/flags_${name}_check.txt")" >&2
          continue
        fi
        rm -f "$OUT/flags_${name}_check.txt"
        # COMPILE_LOG=1: XLA's own timers of each program's compilation (HLO passes, LLVM, ptxas,
        # autotuning) into $OUT/flags_NAME_compile_log.txt. A subshell keeps the log level to this run.
        (
          if [ "${COMPILE_LOG:-0}" = 1 ]; then
            export TF_CPP_MIN_LOG_LEVEL=0
            export TF_CPP_VMODULE=${COMPILE_VMODULE:-gpu_compiler=1,nvptx_compiler=1,compile_module_to_llvm_ir=1,cpu_compiler=1}
          fi
          # Each set exactly as named: without the package's own GPU flag (tars3d_mjx._fast_gpu_compile).
          XLA_FLAGS=$flags TARS3D_FAST_GPU_COMPILE=0 TARS3D_COMPILE_CACHE=/tmp/cache_flags_$name train "flags_$name" "${FLAGS_S:-120}" --task roll \
            --seed 0 --timesteps "${FLAGS_STEPS:-10000000}" --ppo num_evals=3 ${EXTRA:-}
        )
        if [ "${COMPILE_LOG:-0}" = 1 ]; then
          grep -E " time: |Compiling" "runs/flags_$name.log" > "$OUT/flags_${name}_compile_log.txt"
          python3 benchmarks/compile_log_summary.py "$OUT/flags_${name}_compile_log.txt" \
            --json "$OUT/flags_${name}_compile_programs.json" > "$OUT/flags_${name}_compile_programs.txt" 2>&1
        fi
        [ -d "runs/flags_$name" ] && printf '%s\n' "$flags" > "runs/flags_$name/xla_flags.txt"
        cp "runs/flags_$name/timing.json" "$OUT/flags_${name}_timing.json" 2> /dev/null
        cp "runs/flags_$name/metrics.jsonl" "$OUT/flags_${name}_metrics.jsonl" 2> /dev/null
        runs+=("runs/flags_$name")
        summarise compile_flags "${runs[@]}"
        python3 benchmarks/compile_flags_summary.py "${runs[@]}" --json "$OUT/compile_flags_table.json" \
          --card "$(nvidia-smi --query-gpu=name --format=csv,noheader 2> /dev/null | head -1)" --date "$(date -u +%F)" \
          --commit "$(git rev-parse --short HEAD 2> /dev/null)" > /dev/null 2>&1
      done <<< "${COMPILE_FLAGS:-base|
notriton|--xla_gpu_enable_triton_gemm=false
notriton_autotune1|--xla_gpu_enable_triton_gemm=false --xla_gpu_autotune_level=1}" ;;
    ppo_search)
      local name args
      runs=()
      [ "${SEARCH_PARALLEL:-0}" = 1 ] && export XLA_PYTHON_CLIENT_MEM_FRACTION=${SEARCH_MEM_FRACTION:-0.11}
      local seed steps=${SEARCH_STEPS:-30000000} epochs
      epochs=$(((steps + 2539520) / 5079040))  # of about 5.08M steps, the roll config's
      [ "$epochs" -ge 1 ] || epochs=1
      while IFS='|' read -r name args; do
        [ -n "$name" ] || continue
        for seed in ${SEARCH_SEEDS:-10}; do
          TARS3D_COMPILE_CACHE=/tmp/cache_search_${name}_s$seed train "search_${name}_s$seed" "${SEARCH_S:-150}" --task roll \
            --seed "$seed" --timesteps "$steps" --ppo num_evals=$((epochs + 1)) $args ${EXTRA:-} &
          [ "${SEARCH_PARALLEL:-0}" = 1 ] || wait $!
          runs+=("runs/search_${name}_s$seed")
        done
      done <<< "${PPO_VARIANTS:-config|
kl02|desired_kl=0.02
minibatch16|num_minibatches=16 batch_size=512
passes8|num_updates_per_batch=8
unroll10|unroll_length=10
entropy1e3|entropy_cost=0.001}"
      wait
      unset XLA_PYTHON_CLIENT_MEM_FRACTION
      summarise ppo_search "${runs[@]}" ;;
    step_profile)
      timeout --foreground "${STEP_PROFILE_S:-420}" python3 benchmarks/step_profile.py --envs ${STEP_PROFILE_ENVS:-ant roll walk} --num-envs 8192 \
        --json "$OUT/step_profile_8192.json" > "$OUT/step_profile.txt" 2>&1; echo "step_profile: exit $?" >&2 ;;
    ppo)
      timeout --foreground "${PPO_S:-400}" python3 benchmarks/ppo_throughput.py --tasks ${PPO_TASKS:-roll} --num-envs 8192 ${PPO_ARGS:-} --json "$OUT/ppo_throughput_8192.json" \
        > "$OUT/ppo.logs.txt" 2>&1; echo "ppo: exit $?" >&2 ;;
    transform)
      local init=${TRANSFORM_INIT-policies/transform.npz}
      TARS3D_COMPILE_CACHE=/tmp/cache_transform train transform_s0 "$TRANSFORM_S" --task transform --seed 0 \
        ${init:+--init-from "$init"} ${EXTRA:-}
      keep runs/transform_s0
      summarise transform --speed 0.2 runs/transform_s0
      # The GIF needs an OpenGL context that MuJoCo's renderer can make (EGL, else OSMesa); without
      # one the metrics are measured alone and the GIF is rendered elsewhere from the kept run
      # (`MUJOCO_GL=egl tars3d eval runs/transform_s0 --episodes 1 --seconds 20 --video transform.gif`).
      local gl video=()
      gl=$(gl_backend) && video=(--video "$OUT/transform.gif")
      echo "transform: OpenGL for the GIF: ${gl:-none}" >&2
      MUJOCO_GL=$gl python3 -m tars3d_mjx.cli eval runs/transform_s0 --episodes "${TRANSFORM_EPISODES:-256}" --seed 1 \
        --json "$OUT/transform_eval.json" "${video[@]}" > "$OUT/transform_eval.txt" 2>&1
      echo "transform: eval exit $?" >&2
      python3 -m tars3d_mjx.cli run --policy "$OUT/runs/transform_s0/policy.npz" --backend sim \
        --mode-schedule walk:5,roll:5,walk:5,roll:5 > "$OUT/transform_sim.txt" 2>&1
      echo "transform: runtime sim exit $?" >&2 ;;
    terrain_bench)
      local variants=${BENCH_VARIANTS:-"terrain terrain:physics.heightfield_collider=mjx"}
      timeout --foreground "${BENCH_S:-420}" python3 -m tars3d_mjx.cli bench --envs $variants --num-envs ${BENCH_ENVS:-2048 8192} \
        --json "$OUT/bench_terrain.json" > "$OUT/bench_terrain.txt" 2>&1; echo "terrain_bench: bench exit $?" >&2
      timeout --foreground "${PROFILE_S:-240}" python3 benchmarks/physics_profile.py --envs roll $variants --num-envs ${PROFILE_ENVS:-2048} \
        --json "$OUT/physics_profile.json" > "$OUT/physics_profile.txt" 2>&1; echo "terrain_bench: profile exit $?" >&2 ;;
    terrain)
      TARS3D_COMPILE_CACHE=/tmp/cache_terrain train terrain_s0 "${TERRAIN_S:-480}" --task terrain --seed 0 ${EXTRA:-}
      keep runs/terrain_s0
      summarise terrain --speed 0.3 runs/terrain_s0
      runs=()
      for run in runs/roll_s0 runs/roll_nominal_s0 runs/terrain_s0; do [ -f "$run/config.json" ] && runs+=("$run"); done
      timeout --foreground "${TRANSFER_S:-300}" python3 -m tars3d_mjx.cli terrain-transfer "${runs[@]}" --episodes "${TRANSFER_EPISODES:-256}" \
        --amplitudes ${TRANSFER_AMPLITUDES:-0 0.005 0.01 0.0125 0.015 0.02} --json "$OUT/terrain_transfer.json" --plot "$OUT/terrain_transfer.png" > "$OUT/terrain_transfer.txt" 2>&1
      echo "terrain: transfer exit $?" >&2 ;;
    catalogue)
      # The walk and the roll sweeps side by side on the card, each point of both at once.
      local walk_n roll_n walk_steps roll_steps
      read -r walk_n roll_n walk_steps roll_steps < <(python3 -c "import sys; sys.path.insert(0, 'benchmarks')
import catalogue as c; print(len(c.points('walk')), len(c.points('roll')), c.CAMPAIGN_STEPS['walk'], c.CAMPAIGN_STEPS['roll'])")
      for task in ${CATALOGUE_TASKS:-walk roll}; do
        local n=$walk_n steps=${CATALOGUE_WALK_STEPS:-$walk_steps}
        [ "$task" = roll ] && n=$roll_n steps=${CATALOGUE_ROLL_STEPS:-$roll_steps}
        TARS3D_SWEEP_MEMORY=$(python3 -c "print(round(0.85 * $n / ($walk_n + $roll_n), 3))") \
          timeout --foreground "${CATALOGUE_S:-540}" python3 benchmarks/catalogue.py run --task "$task" --out sweeps/catalogue \
          --parallel "$n" --timesteps "$steps" ${EXTRA:-} > "$OUT/catalogue_$task.log" 2>&1 &
      done
      wait
      echo "catalogue: sweeps done" >&2
      local card
      card=$(nvidia-smi --query-gpu=name --format=csv,noheader 2> /dev/null | head -1)
      for task in ${CATALOGUE_TASKS:-walk roll}; do  # where each sweep ran, for `catalogue.py docs`
        [ -d "sweeps/catalogue/$task" ] && python3 -c "import datetime, json, sys
json.dump({'card': sys.argv[1] or None, 'date': datetime.datetime.now(datetime.timezone.utc).date().isoformat(),
           'command': sys.argv[2]}, open(sys.argv[3], 'w'), indent=1)" "$card" \
          "${PARALLEL:+PARALLEL=$PARALLEL }STAGES=\"$STAGES\" CATALOGUE_TASKS=\"${CATALOGUE_TASKS:-walk roll}\"${CATALOGUE_WALK_STEPS:+ CATALOGUE_WALK_STEPS=$CATALOGUE_WALK_STEPS}${CATALOGUE_ROLL_STEPS:+ CATALOGUE_ROLL_STEPS=$CATALOGUE_ROLL_STEPS}${CATALOGUE_S:+ CATALOGUE_S=$CATALOGUE_S}${EXTRA:+ EXTRA=\"$EXTRA\"} bash benchmarks/gpu_campaign.sh" \
          "sweeps/catalogue/$task/machine.json"
      done
      mkdir -p "$OUT/catalogue"
      # With each point's latest checkpoint: a point a time limit stopped is labelled from it later
      # (`python3 benchmarks/catalogue.py label catalogue`, on any machine).
      (cd sweeps/catalogue && { find . \( -name result.json -o -name sweep.json -o -name machine.json -o -name 'results.*' -o -name '*.log' \
        -o -name config.json -o -name metrics.jsonl \) -print0
        for run in */points/*; do
          [ -d "$run" ] && last=$(last_checkpoint "$run") && [ -n "$last" ] && find "$last" -print0
        done; } | tar czf "$OUT/catalogue/catalogue.tgz" --null --no-recursion -T -) ;;
    notebook)
      # The whole notebook (10 to 25 minutes on a GPU) may outlast one campaign: it runs as a
      # detached job (benchmarks/gpu_detached.sh), and a later `STAGES=notebook` on the same
      # machine waits on that job instead of starting another.
      [ -f runs/notebook.detached.pid ] || bash benchmarks/gpu_detached.sh start notebook \
        python3 benchmarks/run_notebook.py --dir runs/notebook --json runs/notebook_times.json --executed runs/notebook_executed.ipynb ${NOTEBOOK_ARGS:-}
      bash benchmarks/gpu_detached.sh wait notebook "${NOTEBOOK_WAIT_S:-540}" > "$OUT/notebook.log.txt" 2>&1
      echo "notebook: exit $? (124: still running, STAGES=notebook waits on)" >&2
      cp runs/notebook_times.json runs/notebook_executed.ipynb "$OUT/" 2> /dev/null ;;
    robustness_roll | robustness_walk)
      local task=${stage#robustness_} kind
      # One report per run, all at once (the runtime half of each in ROBUSTNESS_WORKERS processes), into
      # $OUT/robustness_TASK_KIND.{json,txt}; a run that a stage of this campaign trains is
      # reported once that stage has kept it (its exported policy).
      # Several reports share the card: each takes a share of its memory, not JAX's default 75 %.
      export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.2}
      for kind in ${ROBUSTNESS_KINDS:-robust finetune nominal}; do
        (
          local stage_name waited=0 run base=${kind%_s[0-9]*}
          # runs/TASK_KIND_s0, or runs/TASK_KIND where KIND names its seed (cruise062_s1)
          if [[ $kind =~ _s[0-9]+$ ]]; then run=${task}_$kind; else run=${task}_${kind}_s0; fi
          case $base in  # the stage that trains it: a kind of its own comes from cruise_TASK
            robust) stage_name=randomized_$task ;;
            finetune | nominal) stage_name=${base}_$task ;;
            *) stage_name=cruise_$task ;;
          esac
          if [[ " $STAGES " == *" $stage_name "* || ( ( $base == robust || $base == nominal ) && " $STAGES " == *" robust_$task "* ) ]]; then
            while [ ! -f "$OUT/runs/$run/policy.npz" ] && [ "$waited" -lt "${ROBUSTNESS_WAIT_S:-500}" ]; do
              sleep 5; waited=$((waited + 5))
            done
          fi
          [ -f "runs/$run/config.json" ] || exit 0
          timeout --foreground "${ROBUSTNESS_S:-300}" python3 -m tars3d_mjx.cli robustness "runs/$run" \
            --workers "${ROBUSTNESS_WORKERS:-4}" ${ROBUSTNESS_ARGS:-} \
            --json "$OUT/robustness_${task}_$kind.json" > "$OUT/robustness_${task}_$kind.txt" 2>&1
          echo "$stage $run: exit $?" >&2
        ) &
      done
      local file
      for file in ${ROBUSTNESS_POLICIES:-}; do  # exported policies beside the runs, e.g. the shipped one
        (
          timeout --foreground "${ROBUSTNESS_S:-300}" python3 -m tars3d_mjx.cli robustness "$file" \
            --workers "${ROBUSTNESS_WORKERS:-4}" ${ROBUSTNESS_ARGS:-} \
            --json "$OUT/robustness_${task}_file_$(basename "$file" .npz).json" > "$OUT/robustness_${task}_file_$(basename "$file" .npz).txt" 2>&1
          echo "$stage $file: exit $?" >&2
        ) &
      done
      wait ;;
    cruise_roll)
      # One training per cruise speed, side by side on the card.
      local speed name init=${CRUISE_INIT-runs/roll_robust_s0}
      [ -z "$init" ] || [ -e "$init" ] || { echo "cruise_roll: no $init to start from" >&2; return 1; }
      runs=()
      [ "${CRUISE_PARALLEL:-1}" = 1 ] && export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.3}
      for speed in ${CRUISE_SPEEDS:-0.55 0.62}; do
        name=${CRUISE_PREFIX:-roll_cruise}${speed/./}_s${CRUISE_SEED:-0}
        TARS3D_COMPILE_CACHE=/tmp/cache_$name train "$name" "${CRUISE_S:-$ROBUST_S}" --task roll --seed "${CRUISE_SEED:-0}" ${init:+--init-from "$init"} \
          --timesteps "${CRUISE_STEPS:-40000000}" --set reward.target_speed_m_s="$speed" ${CRUISE_SET-randomize.friction_power=3.0} ${EXTRA:-} &
        [ "${CRUISE_PARALLEL:-1}" = 1 ] || wait $!
        runs+=("runs/$name")
      done
      wait
      keep "${runs[@]}"
      summarise cruise_roll "${runs[@]}" ;;
    robust_roll) robust roll ;;
    robust_walk) robust walk ;;
    randomized_roll | randomized_walk)
      randomized "${stage#randomized_}"; summarise "$stage" "runs/${stage#randomized_}_robust_s0" ;;
    finetune_roll | finetune_walk)
      finetune "${stage#finetune_}" && summarise "$stage" "runs/${stage#finetune_}_finetune_s0" ;;
    nominal_roll | nominal_walk)
      nominal "${stage#nominal_}"; summarise "$stage" "runs/${stage#nominal_}_nominal_s0" ;;
  esac
  echo "== stage $stage done $(date -u +%FT%TZ)" >&2
}
STAGES=${STAGES:-small roll walk ppo}
STAGE_NAMES=" small roll walk startup reset_beside compile_flags ppo step_profile ppo_search cruise_roll terrain_bench terrain catalogue notebook robust_roll robust_walk robustness_roll robustness_walk randomized_roll randomized_walk finetune_roll finetune_walk nominal_roll nominal_walk transform "
for name in $STAGES; do
  case $STAGE_NAMES in *" $name "*) ;; *) echo "unknown stage $name (stages:$STAGE_NAMES)" >&2; exit 2 ;; esac
done
if [ "${PARALLEL:-0}" = 1 ]; then
  export XLA_PYTHON_CLIENT_MEM_FRACTION=${MEM_FRACTION:-0.3}
  for name in $STAGES; do stage "$name" & done
  wait
else
  for name in $STAGES; do stage "$name" & wait $!; done  # in the background: a TERM is handled at once
fi
tar czf "$OUT/metrics.tar.gz" runs/*/metrics.jsonl runs/*/config.json 2>/dev/null || true  # none for the catalogue alone
