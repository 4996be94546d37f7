"""Env configs as a manifest stores them (``to_dict``/``from_dict``, through
``rl.hover.config.config_kwargs``): a JSON round trip gives the same config, an unknown key is
refused by name."""

from __future__ import annotations

import json

import pytest

from cfrl.errors import ConfigError
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig

CONFIGS = [HoverEnvConfig(approach="discrete", start=(0.1, -0.2, 0.3)),
           HoverEnvConfig(start_low=None, start_high=None),
           LowLevelEnvConfig(approach="rates", target=(0.5, 0.0, 1.2), max_rate_dps=(100.0, 100.0, 50.0))]


@pytest.mark.parametrize("cfg", CONFIGS, ids=lambda c: type(c).__name__)
def test_json_round_trip(cfg) -> None:
    again = type(cfg).from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg


@pytest.mark.parametrize(("cls", "what"), [(HoverEnvConfig, "hover env"),
                                          (LowLevelEnvConfig, "low-level env")])
def test_unknown_key_is_named(cls, what: str) -> None:
    d = {**cls().to_dict(), "wingspan": 1.0}
    with pytest.raises(ConfigError, match=f"unknown {what} config keys: wingspan"):
        cls.from_dict(d)
