"""TARS3D's walking leg as the simplest walker with round feet (`analytic/round_foot.py`).

The stance foot frame extended by s puts the 0.1242 m sole's centre s below the axle (L = R + s).
For each extension and (virtual, Asano) slope, the period-one gait is continued from Garcia's
point-foot gait to R/L = R / (R + s). Prints step length, step time, speed, stability and
whether the heel-strike angle stays on the 45 deg sole; writes JSON.

Usage: python experiments/round_foot_walk.py [--json experiments/round_foot_walk.json]
"""

import argparse
import json

from tars3d_mjx.analytic import round_foot

EXTENSIONS_M = (0.004, 0.008, 0.012, 0.016)
GAMMAS = (1e-3, 3e-4, 1e-4, 3e-5, 1e-5)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument("--json", default="experiments/round_foot_walk.json")
  args = parser.parse_args()
  rows = round_foot.tars_walk(EXTENSIONS_M, GAMMAS)
  print("| s mm | R/L | gamma | theta deg | step mm | step s | speed m/s | max abs(lambda) | on the sole |")
  print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
  for r in rows:
    if "error" in r:
      print(f"| {r['extension_m'] * 1e3:.0f} | {r['rho']:.3f} | {r['gamma']:g} | no gait found | | | | | |")
      continue
    print(
      f"| {r['extension_m'] * 1e3:.0f} | {r['rho']:.3f} | {r['gamma']:g} | {abs(r['theta']) * 57.2958:.1f} | "
      f"{r['step_length_m'] * 1e3:.1f} | {r['step_time_s']:.3f} | {r['speed_m_s']:.3f} | "
      f"{max(r['eigenvalue_abs']):.3f} | {'yes' if r['fits_sole'] else 'no'} |"
    )
  from tars3d_mjx.io import atomic_write_text

  atomic_write_text(args.json, json.dumps(rows, indent=2, default=float))


if __name__ == "__main__":
  main()
