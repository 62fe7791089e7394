"""Belt speed profiles: fixed, step change and seeded random (paper Sec. V-A, Table I).

Speeds are roller speeds in rpm, as on the paper's conveyor (50-100 rpm); the belt surface
speed is ``rpm * 2 pi / 60 * roller_radius_m`` (:meth:`WorldConfig.belt_speed`).

A profile is piecewise constant: ``rpms[i]`` holds from ``times_s[i]`` (``times_s[0] == 0``).
A step profile may instead give its change time relative to the object's arrival at the
robot (``step_before_arrival_s``): the env resolves it at reset, once the release time and
the start position of the trial are known (:meth:`BeltProfile.resolved`).
"""

from __future__ import annotations

import bisect
import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from movgrasp.errors import ConfigError
from movgrasp.vocabulary import condition_rpms

KINDS = ("fixed", "step", "random", "piecewise")
UNRESOLVED_S = 1e9  # placeholder change time of a step given relative to the arrival


def _rng(seed: int | np.random.Generator | None, salt: str) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    # A stable integer mix (never Python's hash(), which changes per process). A seed of 2**32 or more
    # (a trial seed of an off-grid speed or position) is mixed whole; smaller ones as always.
    seed = int(seed or 0)
    return np.random.default_rng([seed if seed >= 0 else seed & 0xFFFFFFFF, zlib.crc32(salt.encode())])


@dataclass(frozen=True)
class BeltProfile:
    """Roller speed over time.

    Attributes:
        kind: ``fixed`` | ``step`` | ``random`` | ``piecewise``.
        times_s: start time of each constant segment (first is 0).
        rpms: roller speed of each segment (rpm, > 0).
        step_before_arrival_s: step profiles only: change the speed this long before the
            object would reach the robot at the first speed; resolved by the env at reset.
        name: the condition name it was built from (for logs), else ``kind``.
    """

    kind: str
    times_s: tuple[float, ...]
    rpms: tuple[float, ...]
    step_before_arrival_s: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"profile.kind must be one of {list(KINDS)}, got {self.kind!r}")
        if len(self.rpms) == 0 or len(self.times_s) != len(self.rpms):
            raise ConfigError("profile.times_s and profile.rpms must be non-empty and of equal length")
        for rpm in self.rpms:
            if not isinstance(rpm, (int, float)) or not math.isfinite(rpm) or rpm <= 0:
                raise ConfigError(f"profile.rpm must be > 0, got {rpm!r}")
        if self.times_s[0] != 0 or any(b <= a for a, b in zip(self.times_s, self.times_s[1:])):
            raise ConfigError(f"profile.times_s must start at 0 and increase, got {list(self.times_s)}")
        if self.step_before_arrival_s is not None and not self.step_before_arrival_s > 0:
            raise ConfigError(f"profile.step_before_arrival_s must be > 0, got {self.step_before_arrival_s!r}")
        if not self.name:
            object.__setattr__(self, "name", self.kind)

    # --- constructors ---------------------------------------------------------------
    @classmethod
    def fixed(cls, rpm: float, name: str = "") -> "BeltProfile":
        return cls("fixed", (0.0,), (float(rpm),), name=name or f"fixed-{rpm:g}")

    @classmethod
    def step(
        cls,
        rpm_from: float,
        rpm_to: float,
        *,
        at_s: float | None = None,
        before_arrival_s: float | None = None,
        name: str = "",
    ) -> "BeltProfile":
        """A single change ``rpm_from -> rpm_to``, at ``at_s`` or ``before_arrival_s`` before arrival."""
        name = name or f"step-{rpm_from:g}-{rpm_to:g}"
        if (at_s is None) == (before_arrival_s is None):
            raise ConfigError("profile: a step needs exactly one of at_s or step_before_arrival_s")
        if at_s is not None:
            if not at_s > 0:
                raise ConfigError(f"profile.at_s must be > 0, got {at_s!r}")
            return cls("step", (0.0, float(at_s)), (float(rpm_from), float(rpm_to)), name=name)
        # Unresolved: the change time is a placeholder until the env knows the arrival time.
        return cls("step", (0.0, UNRESOLVED_S), (float(rpm_from), float(rpm_to)), float(before_arrival_s), name)

    @classmethod
    def random(
        cls,
        seed: int | np.random.Generator | None,
        *,
        rpm_range: tuple[float, float] = (50.0, 100.0),
        segment_s: tuple[float, float] = (1.0, 3.0),
        horizon_s: float = 30.0,
        name: str = "random",
    ) -> "BeltProfile":
        """Seeded piecewise-constant speeds, each segment uniform in ``rpm_range``."""
        rng = _rng(seed, "belt-random")
        times, rpms, t = [], [], 0.0
        while t < horizon_s:
            times.append(round(t, 6))
            rpms.append(round(float(rng.uniform(*rpm_range)), 4))
            t += float(rng.uniform(*segment_s))
        return cls("random", tuple(times), tuple(rpms), name=name)

    @classmethod
    def from_condition(
        cls,
        name: str,
        seed: int | np.random.Generator | None = 0,
        *,
        rpm_range: tuple[float, float] = (50.0, 100.0),
        segment_s: tuple[float, float] = (1.0, 3.0),
        step_before_arrival_s: tuple[float, float] = (0.5, 1.5),
        rpm_limits: tuple[float, float] | None = None,
    ) -> "BeltProfile":
        """Build the profile of a condition: ``fixed-<rpm>``, ``step-<a>-<b>`` or ``random``.

        Any speed within ``rpm_limits`` (default: ``rpm_range``) is a condition (Table I's are some:
        :func:`movgrasp.vocabulary.condition_rpms` has the syntax); ``random`` draws its speeds from
        ``rpm_range``, the paper's conveyor range. Step changes happen a seeded time, uniform in
        ``step_before_arrival_s``, before the object would reach the robot at the first speed.
        """
        parsed = condition_rpms(name)
        if parsed is None:
            raise ConfigError(
                f"profile: unknown condition {name!r}; allowed: random, fixed-<rpm>, step-<rpm>-<rpm> (e.g. fixed-65, step-50-67.5)"
            )
        kind, rpms = parsed
        low, high = rpm_range if rpm_limits is None else rpm_limits
        if any(not low <= rpm <= high for rpm in rpms):
            bound = "rpm_range" if rpm_limits is None else "rpm_limits"
            raise ConfigError(f"profile: condition {name!r} is outside {bound} [{low:g}, {high:g}]")
        if kind == "fixed":
            return cls.fixed(rpms[0], name=name)
        if kind == "step":
            lead = float(_rng(seed, "belt-step").uniform(*step_before_arrival_s))
            return cls.step(rpms[0], rpms[1], before_arrival_s=round(lead, 6), name=name)
        return cls.random(seed, rpm_range=rpm_range, segment_s=segment_s, name=name)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "BeltProfile":
        """From ``{"kind": "fixed", "rpm": 75}``, ``{"kind": "step", "rpm_from": 50, "rpm_to": 100,
        "at_s": 3}`` (or ``"step_before_arrival_s"``), ``{"kind": "random", "seed": 3}``,
        ``{"kind": "piecewise", "times_s": [...], "rpms": [...]}`` or ``{"condition": "fixed-68", "seed": 1}``."""
        if not isinstance(values, dict):
            raise ConfigError(f"profile must be a BeltProfile, a condition name or a mapping, got {values!r}")
        v = dict(values)
        if "condition" in v:
            return cls.from_condition(v["condition"], v.get("seed", 0))
        kind = v.get("kind")
        try:
            if kind == "fixed":
                return cls.fixed(float(v["rpm"]), name=v.get("name", ""))
            if kind == "step":
                return cls.step(
                    float(v["rpm_from"]),
                    float(v["rpm_to"]),
                    at_s=v.get("at_s"),
                    before_arrival_s=v.get("step_before_arrival_s"),
                    name=v.get("name", ""),
                )
            if kind == "random":
                return cls.random(v.get("seed", 0), name=v.get("name", "random"))
            if kind == "piecewise":
                return cls(
                    "piecewise",
                    tuple(float(t) for t in v["times_s"]),
                    tuple(float(r) for r in v["rpms"]),
                    name=v.get("name", "piecewise"),
                )
        except KeyError as exc:
            raise ConfigError(f"profile.{exc.args[0]} is required for kind {kind!r}") from None
        raise ConfigError(f"profile.kind must be one of {list(KINDS)}, got {kind!r}")

    # --- use ------------------------------------------------------------------------
    def resolved(self, release_s: float, distance_m: float, roller_radius_m: float) -> "BeltProfile":
        """Absolute-time profile for a trial whose object is released at ``release_s`` and
        must travel ``distance_m`` to reach the robot."""
        if self.step_before_arrival_s is None:
            return self
        speed = self.rpms[0] * 2.0 * math.pi / 60.0 * roller_radius_m
        arrival = release_s + distance_m / speed
        at = max(arrival - self.step_before_arrival_s, 0.05)
        return BeltProfile("step", (0.0, round(at, 6)), self.rpms, None, self.name)

    def rpm_at(self, t: float) -> float:
        """Roller speed (rpm) at time ``t`` (s) of a resolved profile."""
        index = bisect.bisect_right(self.times_s, t) - 1  # as np.searchsorted(side="right"), without the array
        return float(self.rpms[max(index, 0)])

    @property
    def rpm_max(self) -> float:
        return float(max(self.rpms))

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "name": self.name,
            "times_s": [float(t) for t in self.times_s],
            "rpms": [float(r) for r in self.rpms],
            "step_before_arrival_s": self.step_before_arrival_s,
        }
