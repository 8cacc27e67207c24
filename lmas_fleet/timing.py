"""The fleet's clock and noise: simulated seconds pass `speed` times faster than real ones,
and every travel and action time may be scaled by a random factor."""

from __future__ import annotations

import math
import random
import time
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Clock:
    speed: float = 1.0  # simulated seconds per real second
    start: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"--speed {self.speed}: must be more than 0")

    def now_s(self) -> float:
        """Simulated seconds since the fleet started."""
        return (time.monotonic() - self.start) * self.speed


@dataclass
class Noise:
    """A lognormal factor with mean 1 and coefficient of variation `cv` (0: none)."""

    cv: float = 0.0
    rng: random.Random = field(default_factory=lambda: random.Random(0))

    def factor(self) -> float:
        if self.cv <= 0:
            return 1.0
        sigma = math.sqrt(math.log1p(self.cv**2))
        return self.rng.lognormvariate(-(sigma**2) / 2, sigma)
