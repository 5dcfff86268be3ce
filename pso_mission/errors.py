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
    """The caller gave a value that cannot be used (bad coordinate, unknown name...)."""

    exit_code = 2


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
