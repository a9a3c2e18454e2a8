"""Where a training run's wall time goes: the critic warm-up of a run started from a policy file
(`training.critic_warmup`, where there is one), start-up (to the start of the first training
epoch: building the env, compiling; the evaluation of the starting policy runs beside the first
epoch, `compat.evaluations_compiled_once`), then each epoch, checkpoint write and evaluation,
each with the XLA compilations it asked for. The record is rewritten as each phase ends
(`finished` false until the run returns), so a run stopped by a time limit or a crash keeps the
breakdown of what it did.

Compilations are counted from JAX's monitoring event for a backend compile, which fires for every
program JAX hands to XLA, loaded from the persistent cache or not: a phase with none ran only
programs compiled before it.
"""

from __future__ import annotations

import threading
import time

import jax

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
# The two steps before a compile, in Python: tracing a function to a jaxpr and lowering that to MLIR.
TRACE_EVENT = "/jax/core/compile/jaxpr_trace_duration"
LOWER_EVENT = "/jax/core/compile/jaxpr_to_mlir_module_duration"
SLOWEST = 8  # programs kept in the record's `slowest_compiles`, by compile time
PHASES = ("critic_warmup", "startup", "epoch", "checkpoint", "eval")


def process_start_time() -> float | None:
  """The wall-clock time (as `time.time()`) this process started, from Linux's /proc: a run's
  clock that starts there counts Python's imports (JAX, Brax, MuJoCo: seconds) as a user waits
  for them. None where /proc cannot tell."""
  import os

  try:
    with open("/proc/stat") as f:
      boot = next(int(line.split()[1]) for line in f if line.startswith("btime "))
    with open("/proc/self/stat") as f:
      ticks = int(f.read().rsplit(")", 1)[1].split()[19])  # field 22, starttime: clock ticks after boot
    return boot + ticks / os.sysconf("SC_CLK_TCK")
  except (OSError, StopIteration, ValueError, IndexError):
    return None


class PhaseTimer:
  """Times consecutive phases: `end(phase)` closes the phase running since the previous `end`."""

  def __init__(self, t_launch: float | None = None, on_end=None, clock: str = "call"):
    """`on_end(summary)` runs after each phase ends (the trainer rewrites timing.json with it).
    `clock` names where `t_launch` is, for the record: "process" (the process's start, imports
    included) or "call" (the trainer's start)."""
    self._on_end = on_end
    self._clock = clock
    self._finished = False
    self._mark = time.time() if t_launch is None else t_launch
    self._t_launch = self._mark
    self._compiles, self._compile_s = 0, 0.0
    self._python_s = {TRACE_EVENT: 0.0, LOWER_EVENT: 0.0}
    self._python_at_mark = dict(self._python_s)
    self._slowest: list[dict] = []
    self._at_mark = (0, 0.0)
    self._active = True
    self.phases: list[dict] = []
    self._pending: dict = {}
    # JAX keeps its listeners for the process; a closed timer's one stays registered and idle.
    jax.monitoring.register_event_duration_secs_listener(self._on_event)

  def _on_event(self, event: str, duration_s: float, **kwargs) -> None:
    if self._active and event in self._python_s:
      self._python_s[event] += duration_s
    if self._active and event == COMPILE_EVENT:
      self._compiles += 1
      self._compile_s += duration_s
      # JAX names the jitted function (`fun_name`). A phase is named when it ends, so a program
      # keeps the position of the phase it compiled in, named in `summary`.
      # JAX reports a compile in the thread that asked for it: the thread's name tells programs of
      # one name apart (Brax's pmapped reset and training epoch both compile as `jit(_fun)`; the
      # reset's thread is `tars3d-first-reset` where it compiles beside the start-up).
      row = {
        "program": str(kwargs.get("fun_name", "?")),
        "s": duration_s,
        "phase_at": len(self.phases),
        "thread": threading.current_thread().name,
      }
      self._slowest = sorted([*self._slowest, row], key=lambda r: -r["s"])[:SLOWEST]

  def end(self, phase: str) -> dict:
    if phase not in PHASES:
      raise ValueError(f"unknown phase {phase!r}; phases: {', '.join(PHASES)}")
    now = time.time()
    row = {
      "phase": phase,
      "index": sum(p["phase"] == phase for p in self.phases),
      "s": now - self._mark,
      "compiles": self._compiles - self._at_mark[0],
      "compile_s": self._compile_s - self._at_mark[1],
      "trace_s": self._python_s[TRACE_EVENT] - self._python_at_mark[TRACE_EVENT],
      "lower_s": self._python_s[LOWER_EVENT] - self._python_at_mark[LOWER_EVENT],
    }
    self._mark, self._at_mark = now, (self._compiles, self._compile_s)
    self._python_at_mark = dict(self._python_s)
    self.phases.append(row)
    self._pending.update({f"timing/{phase}_s": row["s"], f"timing/{phase}_compiles": row["compiles"]})
    if self._on_end is not None:
      self._on_end(self.summary())
    return row

  def pop_fields(self) -> dict:
    """The `timing/<phase>_s` and `timing/<phase>_compiles` of the phases ended since the last call."""
    fields, self._pending = self._pending, {}
    return fields

  def close(self) -> None:
    self._active = False

  def finish(self) -> dict:
    """Stop counting and mark the record complete: the run returned."""
    self.close()
    self._finished = True
    return self.summary()

  def summary(self) -> dict:
    of = lambda phase, key="s": [round(p[key], 3) for p in self.phases if p["phase"] == phase]
    return {
      "clock": self._clock,
      "total_s": round(time.time() - self._t_launch, 3),
      "critic_warmup_s": (of("critic_warmup") or [None])[0],
      "startup_s": (of("startup") or [None])[0],
      "epoch_s": of("epoch"),
      "checkpoint_s": of("checkpoint"),
      "eval_s": of("eval"),
      "epoch_compiles": of("epoch", "compiles"),
      "eval_compiles": of("eval", "compiles"),
      "compiles": self._compiles,
      "compile_s": round(self._compile_s, 3),
      "trace_s": round(self._python_s[TRACE_EVENT], 3),
      "lower_s": round(self._python_s[LOWER_EVENT], 3),
      # The start-up and the first epoch, where a run waits on compilation: how much of each was
      # XLA compiling, JAX tracing and lowering (the rest: building the env, running, waiting).
      "split": {
        f"{p['phase']} {p['index']}": {k: round(p[k], 3) for k in ("s", "compile_s", "trace_s", "lower_s")}
        for p in self.phases
        if (p["phase"], p["index"]) in (("startup", 0), ("epoch", 0))
      },
      "slowest_compiles": [self._named(r) for r in self._slowest],
      "finished": self._finished,
    }

  def _named(self, row: dict) -> dict:
    """A `slowest_compiles` row: program, seconds, the phase it compiled in ("running": not ended)
    and the thread that compiled it."""
    at = row["phase_at"]
    phase = f"{self.phases[at]['phase']} {self.phases[at]['index']}" if at < len(self.phases) else "running"
    return {"program": row["program"], "s": round(row["s"], 3), "phase": phase, "thread": row["thread"]}


def describe(summary: dict) -> str:
  """One line for the end of a run: start-up, epochs, evaluations, checkpoints, compile time."""

  def spread(values):
    if not values:
      return "none"
    if len(values) == 1:
      return f"{values[0]:.1f} s"
    return f"{len(values)}, first {values[0]:.1f} s, later {min(values[1:]):.1f}-{max(values[1:]):.1f} s"

  warmup = summary.get("critic_warmup_s")
  start = summary.get("split", {}).get("startup 0")
  split = (
    f" (XLA {start['compile_s']:.1f} s, tracing {start['trace_s']:.1f} s, lowering {start['lower_s']:.1f} s)"
    if start
    else ""
  )
  return (
    (f"critic warm-up {warmup:.1f} s; " if warmup is not None else "")
    + f"start-up {summary['startup_s'] or 0:.1f} s{split}; epochs {spread(summary['epoch_s'])}; "
    f"evaluations {spread(summary['eval_s'])}; checkpoint writes {spread(summary['checkpoint_s'])}; "
    f"XLA compilation {summary['compile_s']:.1f} s in {summary['compiles']} programs"
  )
