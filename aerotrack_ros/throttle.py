"""One rule for repeated warnings (node and frame path): a key warns at most once per ``WARN_PERIOD_S``."""

from __future__ import annotations

import time

WARN_PERIOD_S = 5.0


class Throttle:
    """Per key, ``ready(key)`` is true at most once per ``period_s`` (monotonic clock)."""

    def __init__(self, period_s: float = WARN_PERIOD_S) -> None:
        self.period_s = float(period_s)
        self._last: dict[str, float] = {}

    def ready(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -1e9) < self.period_s:
            return False
        self._last[key] = now
        return True
