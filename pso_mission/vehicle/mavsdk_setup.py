"""Process-wide MAVSDK settings the binding does not wrap: its message timeout (ctypes) and its console log."""

from __future__ import annotations

from pso_mission.errors import InputError

__all__ = ["set_message_timeout", "quiet_mavsdk"]


def set_message_timeout(mavsdk, timeout_s: float) -> None:
    """MAVSDK's per-message timeout (default 0.5 s) before it resends; not wrapped by the binding."""
    import ctypes

    from mavsdk.cmavsdk_loader import _cmavsdk_lib as lib

    lib.mavsdk_set_timeout_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.mavsdk_set_timeout_s.restype = None
    lib.mavsdk_set_timeout_s(mavsdk._mavsdk._handle, float(timeout_s))


#: The lowest MAVSDK log level printed (the filter below reads it); above ERROR: none.
_log_floor = 99
_log_filter_installed = False


def _log_filter(level, _message, _file, _line) -> bool:
    return level < _log_floor  # True: MAVSDK does not print it


def quiet_mavsdk(min_level: str = "OFF") -> None:
    """Keep MAVSDK's own console log below ``min_level`` (DEBUG, INFO, WARN, ERROR) quiet;
    ``OFF`` (the default): keep all of it off the console, where pso-mission's own line says
    what failed (MAVSDK's are coloured, repeated each second, and name its C++ sources).

    The filter is installed once per process and later calls only move its floor: the
    binding's ``log_subscribe`` frees the callback it replaces while MAVSDK's threads may
    be calling it, which crashed a process that ran several vehicle commands (a segfault
    in the 20-round test, and within seconds in a loop beside a logging MAVSDK instance).
    """
    global _log_floor, _log_filter_installed
    from mavsdk import LogLevel, log_subscribe

    if min_level.upper() == "OFF":
        floor = 99
    else:
        try:
            floor = int(LogLevel[min_level.upper()])
        except KeyError:
            raise InputError(f"unknown log level {min_level!r}: use DEBUG, INFO, WARN, ERROR or OFF") from None
    _log_floor = floor
    if not _log_filter_installed:
        log_subscribe(_log_filter)
        _log_filter_installed = True
