"""One exception hierarchy for the whole package; the CLI maps it to exit codes."""

from __future__ import annotations

__all__ = [
    "PsoMissionError",
    "InputError",
    "InfeasibleError",
    "FileFormatError",
    "VehicleError",
    "PlanningTimeout",
]


class PsoMissionError(Exception):
    """Root of every error this package raises on purpose.

    The message is one line that names the problem and, where possible, the fix.
    """

    exit_code = 1


class InputError(PsoMissionError, ValueError):
    """The caller gave a value that cannot be used (bad coordinate, unknown name...).

    ``field`` names the offending value the way the library's data name it
    (``requirement.min_plos``, ``climb_limit_deg``); when set, the message starts with
    it, so that the CLI can put the flag its user typed in its place.
    """

    exit_code = 2

    def __init__(self, message: str = "", *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class FileFormatError(InputError):
    """A file (scenario, GeoJSON, .plan, .waypoints) is malformed or unsupported."""


class InfeasibleError(PsoMissionError):
    """The problem is well formed but has no solution (no serving point, no safe path)."""

    exit_code = 3


class PlanningTimeout(InfeasibleError):
    """The planner hit its time limit before finding a feasible path."""


class VehicleError(PsoMissionError):
    """Talking to the vehicle failed: no link, rejected upload, verification mismatch."""

    exit_code = 4
