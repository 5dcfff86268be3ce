"""MAVSDK's console log filter: set again and again while MAVSDK logs, the process lives (one filter per process)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pso_mission.errors import InputError
from pso_mission.vehicle import mavsdk_setup
from pso_mission.vehicle.mavsdk_setup import quiet_mavsdk

ROOT = Path(__file__).resolve().parent.parent


def test_setting_the_log_level_while_mavsdk_logs_does_not_crash_the_process():
    # Each vehicle command sets the level; the tests run many in one process beside a
    # logging sim. When every call replaced the binding's callback, this loop died of a
    # segfault within 3 s in 4 runs of 5 (the 20-round test crashed the same way).
    script = textwrap.dedent("""
        import threading, time
        from mavsdk import ComponentType
        from mavsdk.asyncio import Configuration, Mavsdk
        from pso_mission.vehicle import quiet_mavsdk

        quiet_mavsdk("OFF")
        stop = threading.Event()

        def churn():  # every new instance logs its version from MAVSDK's own thread
            while not stop.is_set():
                Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)).destroy()

        thread = threading.Thread(target=churn)
        thread.start()
        end, calls = time.monotonic() + 3.0, 0
        while time.monotonic() < end:
            quiet_mavsdk(("OFF", "ERROR", "WARN")[calls % 3])
            calls += 1
        quiet_mavsdk("OFF")
        stop.set()
        thread.join()
        print("calls", calls)
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-500:])
    assert int(proc.stdout.split()[-1]) > 100


def test_the_filter_lets_through_only_the_chosen_level_and_above(monkeypatch):
    from mavsdk import LogLevel

    installed = []
    monkeypatch.setattr("mavsdk.log_subscribe", installed.append)
    monkeypatch.setattr(mavsdk_setup, "_log_filter_installed", False)
    monkeypatch.setattr(mavsdk_setup, "_log_floor", mavsdk_setup._log_floor)
    for level in ("warn", "OFF", "ERROR", "debug"):
        quiet_mavsdk(level)
        (keep_quiet,) = installed  # installed once, whatever the calls
        shown = [lv for lv in LogLevel if not keep_quiet(lv, "m", "f.cpp", 1)]
        expected = [] if level == "OFF" else [lv for lv in LogLevel if lv >= LogLevel[level.upper()]]
        assert shown == expected, level
    with pytest.raises(InputError, match="DEBUG, INFO, WARN, ERROR or OFF"):
        quiet_mavsdk("loud")
