"""How a command's effect is recognised in the flight-mode reports (no vehicle: a scripted telemetry)."""

from __future__ import annotations

import asyncio
import enum
import types

from pso_mission.vehicle.commands import _mode_reached


class Mode(enum.Enum):
    POSCTL = 1
    HOLD = 2
    RETURN_TO_LAUNCH = 3


def scripted_link(modes, *, period_s=0.01, disarm_after=None):
    """A link whose flight mode reports are ``modes`` (then silence) and which disarms after ``disarm_after`` reports."""
    link = types.SimpleNamespace(armed=True, closed=False)

    async def subscribe_flight_mode():
        try:
            for k, mode in enumerate(modes):
                if disarm_after is not None and k >= disarm_after:
                    link.armed = False
                yield mode
                await asyncio.sleep(period_s)
            await asyncio.sleep(3600)
        finally:
            link.closed = True

    link.telemetry = types.SimpleNamespace(subscribe_flight_mode=subscribe_flight_mode)
    return link


def test_the_first_confirming_mode_is_returned_and_the_subscription_closed():
    link = scripted_link([Mode.POSCTL, Mode.POSCTL, Mode.RETURN_TO_LAUNCH, Mode.HOLD])
    got = asyncio.run(_mode_reached(link, ("HOLD", "RETURN_TO_LAUNCH"), 5.0, landed_counts=False))
    assert got == "RETURN_TO_LAUNCH" and link.closed


def test_a_vehicle_that_landed_between_two_reports_counts_only_when_landing_counts():
    modes = [Mode.POSCTL] * 4
    link = scripted_link(modes, disarm_after=2)
    assert asyncio.run(_mode_reached(link, ("RETURN_TO_LAUNCH",), 5.0, landed_counts=True)) == "LANDED"
    link = scripted_link(modes, disarm_after=2)
    assert asyncio.run(_mode_reached(link, ("RETURN_TO_LAUNCH",), 0.2, landed_counts=False)) is None
    assert link.closed


def test_no_confirming_mode_within_the_timeout_is_none():
    link = scripted_link([Mode.POSCTL])
    assert asyncio.run(_mode_reached(link, ("HOLD",), 0.1, landed_counts=True)) is None and link.closed
