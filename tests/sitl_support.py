"""Starting and stopping real SITL vehicles (ArduCopter, PX4 with SIH) for the opt-in tests
and the tools (``tools/bench_flight_time.py``, ``tools/sitl_flight.py``).

Run real SITL only under the team's SITL lock, one at a time: PX4 binds fixed ports.
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import IO

from vehicle_support import free_udp_port

__all__ = ["PX4_URL", "ardupilot_defaults", "start_ardupilot", "start_px4", "stop"]

#: Where PX4 SITL sends its MAVLink (its offboard link, UDP 14540).
PX4_URL = "udpin://127.0.0.1:14540"


def ardupilot_defaults(binary: str | Path, given: str | Path | None = None) -> Path | None:
    """ArduCopter's parameter defaults: ``given``, else ``copter.parm`` of the source tree
    ``binary`` was built in (``build/sitl/bin/arducopter``), else None."""
    if given:
        return Path(given)
    candidate = Path(binary).resolve().parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
    return candidate if candidate.exists() else None


def start_ardupilot(binary: str | Path, home, speedup: float, workdir: Path, *, defaults: str | Path | None = None,
                    port: int | None = None, instance: int = 6) -> tuple[subprocess.Popen, str]:
    """ArduCopter SITL (quad) at ``home`` (``lat_deg``, ``lon_deg``, ``alt_m``), sending to
    ``port`` (default a free one); (process, the ground's connection URL).

    ``instance`` (``-I``) offsets ArduPilot's own TCP/UDP ports, so that two SITLs differ.
    """
    binary = Path(binary).resolve()
    defaults = ardupilot_defaults(binary, defaults)
    if defaults is None:
        raise FileNotFoundError(f"no copter.parm beside {binary}: give the parameter defaults file")
    port = port or free_udp_port()
    cmd = [
        str(binary), "--model", "quad", "--speedup", str(speedup), "-w", "--defaults", str(defaults),
        "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_m},0", "--serial0", f"udpclient:127.0.0.1:{port}",
        "--serial1", "none", "--serial2", "none", "-I", str(instance),
    ]
    proc = subprocess.Popen(cmd, cwd=workdir, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    return proc, f"udpin://127.0.0.1:{port}"


def start_px4(build: str | Path, speedup: float, workdir: Path, *, work: Path | None = None
              ) -> tuple[subprocess.Popen, IO[str], str]:
    """PX4 SITL (SIH quadrotor, no Gazebo) from a ``build/px4_sitl_default`` folder; its
    console goes to ``workdir/px4-console.log`` (kept for diagnosis) and its state to
    ``work`` (default ``workdir/px4``). (process, the open console file, the ground's URL).

    SIH keeps its own home (its home parameters changed type across PX4 versions): read it
    back from the vehicle.
    """
    build = Path(build).resolve()
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIM_SPEED_FACTOR=f"{speedup:g}")
    console = open(workdir / "px4-console.log", "w")
    proc = subprocess.Popen([str(build / "bin" / "px4"), "-d", str(build / "etc"), "-w", str(work or workdir / "px4")],
                            cwd=build, env=env, stdin=subprocess.DEVNULL, stdout=console, stderr=subprocess.STDOUT)
    return proc, console, PX4_URL


def stop(proc: subprocess.Popen) -> None:
    """SIGTERM, then SIGKILL after 15 s; waits for the process either way."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
