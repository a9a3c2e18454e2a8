"""The `tars3d` command line: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import sys


def _cmd_bench(args) -> int:
  from tars3d_mjx import bench
  from tars3d_mjx.envs import ENV_NAMES
  names = args.envs or list(ENV_NAMES)
  for n in names:
    if n not in ENV_NAMES:
      raise SystemExit(f"unknown env {n!r}; valid env names: {', '.join(ENV_NAMES)}")
  rows = bench.run_bench(names, args.num_envs, args.steps, args.calls, with_ant=not args.no_ant,
                         progress=lambda m: print(m, file=sys.stderr, flush=True))
  print(bench.format_table(rows))
  if args.json:
    bench.write_json(rows, args.json)
  return 0


def _cmd_assets(args) -> int:
  from tars3d_mjx import model
  for path in model.write_assets():
    print(path)
  return 0


def build_parser() -> argparse.ArgumentParser:
  parser = argparse.ArgumentParser(prog="tars3d", description=__doc__)
  sub = parser.add_subparsers(dest="command", required=True)

  p = sub.add_parser("bench", help="physics steps/s of each env vs Brax MJX ant")
  p.add_argument("--envs", nargs="*", help="env names (default: all)")
  p.add_argument("--num-envs", type=int, nargs="+", default=[2048, 8192])
  p.add_argument("--steps", type=int, default=100, help="control steps per jitted call")
  p.add_argument("--calls", type=int, default=3, help="timed calls")
  p.add_argument("--no-ant", action="store_true", help="skip the Brax ant baseline")
  p.add_argument("--json", help="write the table as JSON here")
  p.set_defaults(fn=_cmd_bench)

  p = sub.add_parser("assets", help="regenerate assets/*.xml from tars3d_mjx/constants.py")
  p.set_defaults(fn=_cmd_assets)
  return parser


def main(argv=None) -> int:
  args = build_parser().parse_args(argv)
  return args.fn(args)


if __name__ == "__main__":
  sys.exit(main())
