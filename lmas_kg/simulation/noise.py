"""Seeded noise on the durations of the physical side (how real plans drift).

A spec is a comma-separated list of terms:
- `lognormal:SIGMA[:TARGETS]` multiplies a duration by a lognormal(0, SIGMA) factor;
- `delay:SECONDS[:TARGETS]` adds a fixed latency (the thesis's ROS messaging delays);
TARGETS is `+`-separated among `processing`, `transport`, `move`, `setup`, `all`
(default `processing` for lognormal, `processing+transport` for delay). E.g.
`lognormal:0.05`, `lognormal:0.02:all`, `delay:0.5,lognormal:0.01`.

Each activity's factor comes from its own generator seeded by (seed, kind, id), so a
draw never depends on the order in which activities happen to run.
"""

from __future__ import annotations

import random
from dataclasses import dataclass

KINDS = ("processing", "transport", "move", "setup")


class NoiseError(ValueError):
    """The noise spec cannot be read."""


@dataclass(frozen=True)
class _Term:
    form: str  # lognormal | delay
    value: float
    targets: frozenset[str]


@dataclass(frozen=True)
class NoiseModel:
    spec: str
    seed: int
    terms: tuple[_Term, ...]

    @classmethod
    def parse(cls, spec: str | None, seed: int = 0) -> NoiseModel | None:
        if not spec or spec.strip().lower() in ("none", "off"):
            return None
        terms = []
        for raw in spec.split(","):
            bits = raw.strip().split(":")
            if len(bits) not in (2, 3) or bits[0] not in ("lognormal", "delay"):
                raise NoiseError(f"cannot read noise term {raw!r} (e.g. lognormal:0.05)")
            try:
                value = float(bits[1])
            except ValueError:
                raise NoiseError(f"not a number in noise term {raw!r}") from None
            if value < 0:
                raise NoiseError(f"negative value in noise term {raw!r}")
            default = "processing" if bits[0] == "lognormal" else "processing+transport"
            targets = set((bits[2] if len(bits) == 3 else default).split("+"))
            if "all" in targets:
                targets = set(KINDS)
            unknown = targets - set(KINDS)
            if unknown:
                raise NoiseError(f"unknown noise target(s) {sorted(unknown)} in {raw!r}")
            terms.append(_Term(bits[0], value, frozenset(targets)))
        return cls(spec, seed, tuple(terms))

    def duration(self, kind: str, key: str, nominal: float) -> float:
        """The noisy duration of activity `key` of `kind` whose planned duration is `nominal`."""
        out = nominal
        for i, term in enumerate(self.terms):
            if kind not in term.targets:
                continue
            if term.form == "lognormal":
                rng = random.Random(f"{self.seed}:{i}:{kind}:{key}")
                out *= rng.lognormvariate(0.0, term.value)
            else:
                out += term.value
        return out
