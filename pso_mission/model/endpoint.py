"""The serving region (docs/model.md §3): where the link meets the user's requirement.

A requirement is one of: minimum P_LoS, minimum fraction of the rate at B (the point
straight above the user at local altitude ``reference_alt_m``), or minimum rate in
Mbit/s. Altitudes are local z (metres above the origin), like every ENU coordinate. At a fixed altitude
the region is a disc around B; :meth:`ServingRegion.radius_at` gives its radius.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from . import channel as ch
from ..errors import InfeasibleError, InputError

__all__ = ["RequirementKind", "Requirement", "ServingRegion"]


class RequirementKind(str, enum.Enum):
    MIN_PLOS = "min_plos"
    MIN_RATE_FRACTION = "min_rate_fraction"
    MIN_RATE_MBPS = "min_rate_mbps"


@dataclass(frozen=True)
class Requirement:
    """What the user's link must meet; ``value`` is P_LoS, a fraction or Mbit/s."""

    kind: RequirementKind
    value: float

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "kind", RequirementKind(self.kind))
        except ValueError:
            valid = ", ".join(k.value for k in RequirementKind)
            raise InputError(f"requirement {self.kind!r} is unknown: use one of {valid}", field="requirement") from None
        v = self.value
        name = f"requirement.{self.kind.value}"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{name} {v!r} is not a number", field=name)
        if self.kind is RequirementKind.MIN_PLOS and not 0.0 < v <= 1.0:
            raise InputError(f"{name} {v:g} must be in (0, 1]", field=name)
        if self.kind is RequirementKind.MIN_RATE_FRACTION and not 0.0 < v <= 1.0:
            raise InputError(f"{name} {v:g} must be in (0, 1]", field=name)
        if self.kind is RequirementKind.MIN_RATE_MBPS and not v > 0.0:
            raise InputError(f"{name} {v:g} must be positive", field=name)

    @staticmethod
    def from_dict(data: dict) -> "Requirement":
        """``{"min_plos": 0.83}`` (exactly one key) to a Requirement."""
        if not isinstance(data, dict) or len(data) != 1:
            valid = ", ".join(k.value for k in RequirementKind)
            raise InputError(f"requirement needs exactly one of {valid}; got {data!r}", field="requirement")
        (kind, value), = data.items()
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"requirement.{kind} must be a number, got {value!r}", field=f"requirement.{kind}")
        return Requirement(kind, float(value))

    @staticmethod
    def parse(text: str) -> "Requirement":
        """``"min_plos=0.83"`` (or ``min_rate_fraction=0.97``, ``min_rate_mbps=10``) to a Requirement.

        >>> Requirement.parse("min_rate_mbps=10").describe()
        'rate >= 10 Mbit/s'
        """
        kind, sep, value = str(text).partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not math.isfinite(number):
            valid = ", ".join(k.value for k in RequirementKind)
            raise InputError(f"requirement {text!r} is not KIND=VALUE: use one of {valid}, e.g. min_plos=0.83",
                             field="requirement")
        return Requirement(kind.strip(), number)

    def __str__(self) -> str:
        """The form :meth:`parse` reads: ``min_plos=0.83``."""
        return f"{self.kind.value}={self.value!r}"

    def to_dict(self) -> dict:
        return {self.kind.value: self.value}

    def describe(self) -> str:
        if self.kind is RequirementKind.MIN_PLOS:
            return f"P_LoS >= {self.value:g}"
        if self.kind is RequirementKind.MIN_RATE_FRACTION:
            return f"rate >= {self.value:g} x rate at B"
        return f"rate >= {self.value:g} Mbit/s"


@dataclass(frozen=True)
class ServingRegion:
    """The set of UAV positions whose link to ``user_enu`` meets ``requirement``.

    ``reference_alt_m`` is the local z of B, the point straight above the user.
    ``margin_m`` shrinks the region horizontally: a point counts as served only if
    the point ``margin_m`` further from the user would be too, so a vehicle that holds
    within ``margin_m`` of the planned point still meets the requirement.
    """

    user_enu: tuple[float, float, float]
    channel: ch.ChannelParams
    requirement: Requirement
    reference_alt_m: float
    margin_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin_m) and self.margin_m >= 0):
            raise InputError(
                f"serving_margin_m {self.margin_m!r} must be zero or a positive number of metres", field="serving_margin_m"
            )

    @property
    def user(self) -> np.ndarray:
        return np.asarray(self.user_enu, dtype=float)

    @property
    def point_b(self) -> np.ndarray:
        """B: straight above the user, at local altitude ``reference_alt_m``."""
        return np.array([self.user[0], self.user[1], self.reference_alt_m])

    @property
    def rate_b_mbps(self) -> float:
        return float(ch.rate_mbps(self.point_b, self.user, self.channel)[0])

    def metric(self, points_enu: np.ndarray) -> np.ndarray:
        """The requirement's quantity at each point, ``(n, 3) -> (n,)``."""
        points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
        kind = self.requirement.kind
        if kind is RequirementKind.MIN_PLOS:
            return ch.plos(points, self.user, self.channel)
        rate = ch.rate_mbps(points, self.user, self.channel)
        if kind is RequirementKind.MIN_RATE_FRACTION:
            return rate / self.rate_b_mbps
        return rate

    def satisfied(self, points_enu: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether each point meets the requirement with the margin, ``(n, 3) -> (n,)`` bool."""
        points = np.asarray(points_enu, dtype=float).reshape(-1, 3)
        if self.margin_m > 0:
            offset = points[:, :2] - self.user[:2]
            distance = np.hypot(offset[:, 0], offset[:, 1])
            unit = np.where(distance[:, None] > 0, offset / np.where(distance > 0, distance, 1.0)[:, None], [1.0, 0.0])
            points = points.copy()
            points[:, :2] += self.margin_m * unit
        return self.metric(points) >= self.requirement.value - tol

    def radius_at(self, alt_m: float) -> float:
        """Horizontal radius of the region at altitude ``alt_m`` (local z), or -1 if empty.

        The margin is taken off: a region narrower than the margin is empty.

        >>> from pso_mission.model.channel import preset
        >>> r = ServingRegion((0, 0, 0), preset("paper"), Requirement("min_plos", 0.83), 800)
        >>> round(r.radius_at(800.0), 1), r.radius_at(0.0)
        (316.8, -1.0)
        """
        radius = self._raw_radius_at(alt_m)
        if radius < 0 or radius < self.margin_m:
            return -1.0
        return radius - self.margin_m

    def _raw_radius_at(self, alt_m: float) -> float:
        h_rel = alt_m - self.user[2]
        if h_rel <= 0:
            return -1.0
        kind, value = self.requirement.kind, self.requirement.value
        if kind is RequirementKind.MIN_PLOS:
            p = self.channel
            if value > p.b1 * (90.0 - p.zeta_deg) ** p.b2 + 1e-12:
                return -1.0
            theta_deg = p.zeta_deg + (value / p.b1) ** (1.0 / p.b2)
            if theta_deg >= 90.0:
                return 0.0
            return float(h_rel / math.tan(math.radians(theta_deg)))

        def excess(r_m: float) -> float:
            point = self.user + np.array([r_m, 0.0, h_rel])
            return float(self.metric(point)[0]) - value

        if excess(0.0) < 0:
            return -1.0
        hi = max(h_rel, 1.0)
        while excess(hi) >= 0:
            hi *= 2.0
            if hi > 1e7:
                return hi
        return float(brentq(excess, 0.0, hi, xtol=1e-9))

    def nearest_point(self, from_enu: np.ndarray, alt_m: float) -> np.ndarray:
        """Point of the disc at ``alt_m`` horizontally nearest to ``from_enu`` (no obstacles)."""
        radius = self.radius_at(alt_m)
        if radius < 0:
            raise InfeasibleError(
                f"no point at altitude {alt_m:g} m meets {self.requirement.describe()}: "
                "raise the altitude or relax the requirement"
            )
        start = np.asarray(from_enu, dtype=float)
        offset = start[:2] - self.user[:2]
        distance = float(np.hypot(*offset))
        if distance <= radius:
            return np.array([start[0], start[1], alt_m])
        xy = self.user[:2] + offset * (radius / distance)
        return np.array([xy[0], xy[1], alt_m])
