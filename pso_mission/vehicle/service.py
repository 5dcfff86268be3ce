"""The measured service: the share of the hold at the serving point during which the requirement held.

One function for ``fly``'s summary and the flight plot alike, over the same logged
samples: each sample's ``requirement_met`` holds until the next sample (zero-order hold,
as :func:`pso_mission.vehicle.flightlog.summarize` weighs them), and the share is the part of
the window ``[start_s, end_s]`` it covers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["held_share", "DEFAULT_SERVE_S", "DEFAULT_MIN_SHARE"]

#: Hold measured at the serving point when the mission sets none (vehicle seconds).
DEFAULT_SERVE_S = 30.0
#: ``fly`` succeeds only if the requirement held at least this share of the hold.
DEFAULT_MIN_SHARE = 0.9


def held_share(times_s, met, start_s: float, end_s: float) -> float:
    """Share of ``[start_s, end_s]`` during which ``met`` held; NaN for an empty window.

    times_s: (n,) increasing sample times; met: (n,) bool. Before the first sample
    nothing is known (counted as not held); the last sample holds to ``end_s``.

    >>> held_share([0.0, 1.0, 2.0, 3.0], [True, False, True, True], 0.0, 4.0)
    0.75
    >>> held_share([0.0, 10.0], [True, False], 5.0, 10.0)
    1.0
    >>> held_share([], [], 0.0, 1.0)
    0.0
    """
    t = np.asarray(times_s, dtype=float).reshape(-1)
    m = np.asarray(met, dtype=bool).reshape(-1)
    if not end_s > start_s:
        return float("nan")
    if len(t) == 0:
        return 0.0
    starts = np.clip(t, start_s, end_s)
    ends = np.clip(np.append(t[1:], max(end_s, t[-1])), start_s, end_s)
    covered = float(np.sum((ends - starts)[m]))
    return covered / (end_s - start_s)
