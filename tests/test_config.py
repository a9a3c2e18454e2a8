"""Dotted-key overrides: values parsed from the command line, checked by type and range."""

import math

import pytest

import tars3d_mjx
from tars3d_mjx.config import apply_overrides, parse_assignments, parse_value


def test_values_parse_to_the_types_the_configs_hold():
  assert parse_value("3") == 3 and parse_value("0.5") == 0.5 and parse_value("true") is True
  assert parse_value("none") is None and parse_value("euler") == "euler"
  assert parse_value("200,100,50") == (200, 100, 50) and parse_value("(200, 100, 50)") == (200, 100, 50)
  assert parse_value("()") == () and parse_value("[ ]") == ()
  assert parse_assignments(["a.b=1", "c=x,y"]) == {"a.b": 1, "c": ("x", "y")}
  with pytest.raises(ValueError, match=r"'alive' is not of the form key=value"):
    parse_assignments(["alive"])


@pytest.mark.parametrize("text", ["nan", "inf", "-inf"])
def test_non_finite_numbers_are_refused(text):
  cfg = tars3d_mjx.default_config("roll")
  assert not math.isfinite(parse_value(text))
  with pytest.raises(ValueError, match=r"'reward.scales.alive' must be a finite number"):
    apply_overrides(cfg, {"reward.scales.alive": parse_value(text)})


def test_tuples_override_tuples():
  from tars3d_mjx import ppo_config

  cfg = apply_overrides(ppo_config.ppo_config("roll", "tiny"), {"policy_layers": parse_value("64,64")})
  assert cfg.policy_layers == (64, 64)
  with pytest.raises(ValueError, match=r"'policy_layers' expects tuple, got 64"):
    apply_overrides(cfg, {"policy_layers": 64})
