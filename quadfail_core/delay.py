"""The scenario's `delay:`: state and command transport delays in whole control periods, and jitter.

At period k the controller sees the measured state of period k - state_periods, and the plant applies
the command computed at period k - command_periods (before that: the first measurement, and the
plant's initial rotor speeds). `jitter_s` is wall-clock only: the real-time sim node publishes each
state a uniform [0, jitter_s] late. Eval and lockstep are deterministic and ignore it. `compensate`:
the controller knows both delays and predicts the state its command will meet
(`quadfail_controller/delay_compensation.py`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from quadfail_core.errors import ConfigError

_DELAY_KEYS = ("state_periods", "command_periods", "jitter_s", "compensate")


@dataclass(frozen=True)
class DelaySpec:
    state_periods: int = 0
    command_periods: int = 0
    jitter_s: float = 0.0
    compensate: bool = False  # the controller predicts over state_periods + command_periods

    @property
    def none(self) -> bool:
        """No delay in eval and lockstep (jitter aside): the undelayed path, bit for bit."""
        return self.state_periods == 0 and self.command_periods == 0


def delay_from_value(source: str, value: Any, control_period_s: float, where: str = "delay") -> DelaySpec:
    if not isinstance(value, dict):
        raise ConfigError(f"{source}: field '{where}' must be a mapping of {', '.join(_DELAY_KEYS)}, got {value!r}")
    for key in value:
        if key not in _DELAY_KEYS:
            raise ConfigError(f"{source}: unknown key '{where}.{key}' (known: {', '.join(_DELAY_KEYS)})")
    periods = {}
    for key in ("state_periods", "command_periods"):
        number = value.get(key, 0)
        if isinstance(number, bool) or not isinstance(number, int) or number < 0:
            raise ConfigError(f"{source}: field '{where}.{key}' must be a whole number of control periods >= 0, "
                              f"got {number!r}")
        periods[key] = number
    jitter = value.get("jitter_s", 0.0)
    if (isinstance(jitter, bool) or not isinstance(jitter, (int, float)) or not math.isfinite(jitter)
            or not 0.0 <= jitter < control_period_s):
        # Below one period: a state published later than the next tick would overtake its successor.
        raise ConfigError(f"{source}: field '{where}.jitter_s' must be a number in [0, {control_period_s:g}) s "
                          f"(less than the control period), got {jitter!r}")
    compensate = value.get("compensate", False)
    if not isinstance(compensate, bool):
        raise ConfigError(f"{source}: field '{where}.compensate' must be true or false, got {compensate!r}")
    return DelaySpec(periods["state_periods"], periods["command_periods"], float(jitter), compensate)
