"""PPO training throughput: Brax `ppo.train` on a TARS3D env against Brax's own MJX `ant`.

Both runs use the same PPO settings (the full GPU config of `tars3d_mjx.ppo_config.ppo_config`,
with `num_envs` varied and the batch fitted to it as `tars3d train` does), the same network
factory and the same `ppo.train`; only the env differs, and its training wrappers: a TARS3D env
in its own (`tars3d_mjx.envs.wrappers`: Brax's, with an auto-reset of the physics state's
fields), as `tars3d train` trains it, and with `--brax-wrappers-too` in Brax's as well.
Throughput is the mean of Brax's own `training/sps` (env steps per second of training) over the
epochs after the second: the first two epochs compile (the second again, for the weak types of
the state the first returns; on the 2-core CPU they ran 10 steps/s, the third 5,600), which made
an H100 figure from the last of two epochs (ant, 2048 envs: 76,860 steps/s) meaningless. Brax's evaluations are off
(`run_evals=False`): each is 1000 sequential steps, about 30 s on an H100, and they are not
training. Prints a table and writes JSON.

Usage: python benchmarks/ppo_throughput.py [--tasks roll walk roll:physics.max_contact_points=4] [--num-envs 2048 8192]
       [--devices 1 2 4 8] [--brax-wrappers-too] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import jax


def run_one(
  env, num_envs: int, epochs: int, updates: int, size: str = "full", devices: int = 0, brax_wrappers: bool = False
) -> dict:
  """Brax's `ppo.train` of `env`; a TARS3D env in its own training wrappers (as `tars3d train`
  trains it: `envs.wrappers.wrap`) unless `brax_wrappers`."""
  from brax.training.agents.ppo import train as ppo_train

  from tars3d_mjx import ppo_config
  from tars3d_mjx.envs import wrappers

  cfg = ppo_config.ppo_config("roll", size)
  cfg.num_envs = num_envs
  ppo_config.fit_batch_to_envs(cfg, ppo_config.ppo_config("roll", size))
  cfg.max_devices_per_host = devices or jax.local_device_count()
  ppo_config.check_batch(cfg, cfg.max_devices_per_host)
  per_step = cfg.batch_size * cfg.unroll_length * cfg.num_minibatches
  kwargs = ppo_config.ppo_train_kwargs(cfg)
  own = bool(wrappers.state_fields(env)) and not brax_wrappers
  if own:
    kwargs["wrap_env_fn"] = wrappers.wrap
  sps, times = [], []
  t0 = time.time()

  def progress(step, metrics):
    times.append((int(step), time.time() - t0))
    if "training/sps" in metrics:
      sps.append(float(metrics["training/sps"]))

  ppo_train.train(
    environment=env,
    num_timesteps=epochs * updates * per_step,
    num_evals=epochs + 1,
    **kwargs,
    seed=0,
    progress_fn=progress,
    log_training_metrics=False,
    run_evals=False,
  )
  return {
    "num_envs": num_envs,
    "wrappers": "tars3d" if own else "brax",
    "devices": cfg.max_devices_per_host,
    "batch_size": cfg.batch_size,
    "num_minibatches": cfg.num_minibatches,
    "steps_per_s": sum(sps[2:]) / len(sps[2:]),
    "all_epoch_sps": sps,
    "first_epoch_end_s": times[0][1] if times else None,
    "total_s": time.time() - t0,
  }


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--tasks", nargs="+", default=["roll"])
  parser.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192])
  parser.add_argument("--epochs", type=int, default=4, help="epochs; those after the second are timed")
  parser.add_argument("--updates", type=int, default=10, help="PPO updates per epoch")
  parser.add_argument(
    "--devices",
    type=int,
    nargs="+",
    default=[0],
    help="local devices to train on (Brax's max_devices_per_host; 0: all), e.g. 1 2 4 8 for scaling",
  )
  parser.add_argument(
    "--brax-wrappers-too",
    action="store_true",
    help="each task again in Brax's training wrappers (auto-reset of the whole mjx.Data) beside its own",
  )
  parser.add_argument("--tiny", action="store_true", help="the tiny CPU PPO config (a smoke run)")
  parser.add_argument("--json")
  args = parser.parse_args()
  if args.epochs < 3:
    parser.error(f"--epochs {args.epochs}: at least 3 (the first two compile)")
  from tars3d_mjx import compat

  compat.import_mjx()
  compat.install()
  from brax import envs as brax_envs

  from tars3d_mjx import bench
  from tars3d_mjx.io import atomic_write_text

  device = str(jax.devices()[0].device_kind)
  rows = []

  def save():  # after every row: a `timeout` cut keeps what was measured
    if args.json:
      atomic_write_text(args.json, json.dumps({"device": device, "jax": jax.__version__, "rows": rows}, indent=2))

  for devices in args.devices:
    if devices > jax.local_device_count():
      parser.error(f"--devices {devices}: this host has {jax.local_device_count()}")
    for n in args.num_envs:
      ant = run_one(
        brax_envs.get_environment("ant", backend="mjx"),
        n,
        args.epochs,
        args.updates,
        "tiny" if args.tiny else "full",
        devices,
      )
      rows.append({"env": "ant", **ant})
      print(
        f"ant {n} envs, {ant['devices']} devices: {ant['steps_per_s']:,.0f} steps/s ({ant['total_s']:.0f} s)",
        flush=True,
      )
      save()
      for task, brax_wrappers in [(t, b) for t in args.tasks for b in (False, True)[: 1 + args.brax_wrappers_too]]:
        env, _ = bench.make_env(task)  # a task, or a task with overrides: "roll:physics.max_contact_points=4"
        r = run_one(env, n, args.epochs, args.updates, "tiny" if args.tiny else "full", devices, brax_wrappers)
        name = f"{task} (Brax's wrappers)" if brax_wrappers else task
        r = {"env": name, **r, "ratio_to_ant": r["steps_per_s"] / ant["steps_per_s"]}
        rows.append(r)
        print(
          f"{name} {n} envs, {r['devices']} devices: {r['steps_per_s']:,.0f} steps/s, "
          f"{r['ratio_to_ant']:.2f} x ant ({r['total_s']:.0f} s)",
          flush=True,
        )
        save()
  print(f"\nPPO env steps/s, {device}, jax {jax.__version__}")
  print(
    "| env | envs | devices | batch x minibatches | steps/s | / ant | total s |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
  )
  for r in rows:
    ratio = f"**{r['ratio_to_ant']:.2f}**" if "ratio_to_ant" in r else ""
    print(
      f"| {r['env']} | {r['num_envs']} | {r['devices']} | {r['batch_size']} x {r['num_minibatches']} | {r['steps_per_s']:,.0f} | {ratio} | {r['total_s']:.0f} |"
    )


if __name__ == "__main__":
  main()
