"""Dotted-key overrides of `ml_collections.ConfigDict`s, validated before anything compiles."""

from __future__ import annotations

import math
from typing import Any, Mapping

import ml_collections


def flat_keys(config: ml_collections.ConfigDict, prefix: str = "") -> list[str]:
  """All leaf keys of a config, dotted: ['reward.scales.alive', ...]."""
  keys = []
  for name, value in config.items():
    key = f"{prefix}{name}"
    if isinstance(value, ml_collections.ConfigDict):
      keys.extend(flat_keys(value, key + "."))
    else:
      keys.append(key)
  return sorted(keys)


def parse_value(text: str) -> Any:
  """A command-line value: int, float, bool, None or a plain string, in that order; a value
  with commas is a tuple of such values (e.g. policy_layers=200,100,50 or (200, 100, 50)); "()" or
  "[]" is the empty tuple (e.g. task.locked_hips=())."""
  stripped = text.strip()
  if stripped.replace(" ", "") in ("()", "[]"):
    return ()
  if "," in stripped:
    inner = stripped[1:-1] if stripped[:1] in "([" and stripped[-1:] in ")]" else stripped
    return tuple(parse_value(part) for part in inner.split(",") if part.strip())
  lowered = stripped.lower()
  if lowered in ("true", "false"):
    return lowered == "true"
  if lowered in ("none", "null"):
    return None
  for kind in (int, float):
    try:
      return kind(text)
    except ValueError:
      pass
  return text


def parse_assignments(items: list[str] | None) -> dict[str, Any]:
  """['a.b=1', 'c=x'] -> {'a.b': 1, 'c': 'x'}; a malformed item raises ValueError."""
  out = {}
  for item in items or ():
    key, sep, value = item.partition("=")
    if not sep or not key:
      raise ValueError(f"override {item!r} is not of the form key=value (e.g. reward.scales.alive=0.5)")
    out[key.strip()] = parse_value(value)
  return out


def parse_override_list(text: str) -> dict[str, Any]:
  """'a.b=1,c=x' (an env spec's or a setting's overrides, comma-separated) -> {'a.b': 1, 'c': 'x'};
  "" -> {}."""
  return parse_assignments([item for item in text.split(",") if item])


def apply_overrides(
  config: ml_collections.ConfigDict, overrides: Mapping[str, Any] | None, what: str = "config"
) -> ml_collections.ConfigDict:
  """A copy of `config` with dotted-key `overrides` applied.

  A key that does not exist, or a value whose type does not match the default's (ints are
  accepted for floats), raises ValueError naming the key and the valid keys.
  """
  config = ml_collections.ConfigDict(config.to_dict())
  valid = flat_keys(config)
  for key, value in (overrides or {}).items():
    if key not in valid:
      raise ValueError(f"unknown {what} key {key!r}; valid keys: {', '.join(valid)}")
    *parents, leaf = key.split(".")
    node = config
    for p in parents:
      node = node[p]
    default = node[leaf]
    if default is not None and value is not None:
      if isinstance(default, bool) != isinstance(value, bool):
        raise ValueError(f"{what} key {key!r} expects {type(default).__name__}, got {value!r}")
      if isinstance(default, float) and isinstance(value, int):
        value = float(value)
      if isinstance(default, (tuple, list)) and isinstance(value, (tuple, list)):
        value = type(default)(value)
      if not isinstance(value, type(default)):
        raise ValueError(f"{what} key {key!r} expects {type(default).__name__}, got {value!r}")
      if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{what} key {key!r} must be a finite number, got {value!r}")
    with node.ignore_type():
      node[leaf] = value
  return config
