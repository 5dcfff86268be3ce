"""Connection strings as MAVSDK, MAVProxy and QGroundControl users type them (#14 item 2).

Each accepted form is mapped to MAVSDK's URL and then used for a real upload to the
built-in vehicle (TCP and serial through small bridges to the vehicle's UDP socket);
the waiting line and the time-out are checked without any vehicle.
"""

from __future__ import annotations

import json
import os
import pty
import selectors
import socket
import threading
import time
import tty

import pytest
from vehicle_support import free_udp_port, line_mission, plan_metadata, sim_running, SimThread

from pso_mission.mavlink.files import write_mission
from pso_mission.cli import main
from pso_mission.vehicle.connection import ACCEPTED_FORMS, DEFAULT_BAUD, parse_connection
from pso_mission.errors import InputError
from pso_mission.sim import SimConfig

TABLE = [
    ("udpin://127.0.0.1:14540", "udpin://127.0.0.1:14540"),
    ("udpin://:14540", "udpin://0.0.0.0:14540"),
    ("udpout://10.0.0.2:14550", "udpout://10.0.0.2:14550"),
    ("udp://:14540", "udpin://0.0.0.0:14540"),
    ("udp://127.0.0.1:14540", "udpin://127.0.0.1:14540"),
    ("tcp://127.0.0.1:5760", "tcpout://127.0.0.1:5760"),
    ("tcpout://sitl.local:5760", "tcpout://sitl.local:5760"),
    ("tcpin://0.0.0.0:5760", "tcpin://0.0.0.0:5760"),
    ("udp:127.0.0.1:14550", "udpin://127.0.0.1:14550"),
    ("udpin:0.0.0.0:14540", "udpin://0.0.0.0:14540"),
    ("udpout:192.168.1.10:14550", "udpout://192.168.1.10:14550"),
    ("tcp:127.0.0.1:5760", "tcpout://127.0.0.1:5760"),
    ("tcpin:0.0.0.0:5760", "tcpin://0.0.0.0:5760"),
    ("127.0.0.1:14540", "udpin://127.0.0.1:14540"),
    ("localhost:14550", "udpin://localhost:14550"),
    ("[::1]:14550", "udpin://[::1]:14550"),
    ("/dev/ttyACM0", f"serial:///dev/ttyACM0:{DEFAULT_BAUD}"),
    ("/dev/ttyACM0,115200", "serial:///dev/ttyACM0:115200"),
    ("serial:///dev/ttyUSB0:921600", "serial:///dev/ttyUSB0:921600"),
    ("serial:///dev/ttyUSB0", f"serial:///dev/ttyUSB0:{DEFAULT_BAUD}"),
    ("COM3,57600", "serial://COM3:57600"),
]


def _write_mission(monkeypatch, tmp_path, mission) -> None:
    """``mission`` as ./m.plan in a fresh working folder (the commands read a real file)."""
    write_mission(tmp_path / "m.plan", mission)
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("typed,url", TABLE)
def test_each_typed_form_maps_to_the_mavsdk_url(typed, url):
    connection = parse_connection(typed)
    assert connection.url == url
    assert connection.given == typed
    assert url in connection.describe() and (typed == url or typed in connection.describe())


def test_baud_option_applies_to_serial_only():
    assert parse_connection("/dev/ttyACM0", baud=115200).url == "serial:///dev/ttyACM0:115200"
    assert parse_connection("/dev/ttyACM0,115200", baud=115200).url == "serial:///dev/ttyACM0:115200"
    with pytest.raises(InputError, match="--baud says 9600"):
        parse_connection("/dev/ttyACM0,115200", baud=9600)
    with pytest.raises(InputError, match="serial"):
        parse_connection("udp:127.0.0.1:14550", baud=57600)


@pytest.mark.parametrize("typed", [
    "", "bogus", "udp:", "udp:127.0.0.1", "udpin://127.0.0.1:0", "udpin://127.0.0.1:99999", "http://127.0.0.1:80",
    "udpin://bad host:14540", "127.0.0.1:port", "/dev/ttyACM0,fast", "serial://", "tcp://:5760",
])
def test_anything_else_is_one_line_listing_the_accepted_forms(typed, capsys):
    with pytest.raises(InputError) as info:
        parse_connection(typed)
    assert ACCEPTED_FORMS in str(info.value) and "\n" not in str(info.value)
    code = main(["upload", "m.plan", "--connect", typed])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "udp:HOST:PORT" in err


def _upload(capsys, monkeypatch, tmp_path, form, *extra):
    _write_mission(monkeypatch, tmp_path, line_mission(2))
    code = main(["upload", "m.plan", "--connect", form, "--timeout", "10", "--json", *extra])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out), err


@pytest.mark.parametrize("template", ["udpin://127.0.0.1:{p}", "udp://:{p}", "udp:127.0.0.1:{p}", "udpin:127.0.0.1:{p}",
                                      "127.0.0.1:{p}", "udpin://0.0.0.0:{p}"])
def test_listening_forms_reach_the_built_in_vehicle(template, capsys, monkeypatch, tmp_path):
    with sim_running() as (url, _sim):
        port = int(url.rsplit(":", 1)[1])
        form = template.format(p=port)
        data, err = _upload(capsys, monkeypatch, tmp_path, form)
    assert data["connect"] == parse_connection(form).url and data["connect_given"] == form
    assert data["verified"] is True and data["mission_items"] == len(line_mission(2).items)
    if form != data["connect"]:
        assert f"connecting to {data['connect']} (from {form})" in err


@pytest.mark.parametrize("template", ["udpout://127.0.0.1:{p}", "udpout:127.0.0.1:{p}"])
def test_sending_forms_reach_a_listening_built_in_vehicle(template, capsys, monkeypatch, tmp_path):
    port = free_udp_port()
    with SimThread(SimConfig(connect_url=f"udpin://127.0.0.1:{port}")):
        data, _ = _upload(capsys, monkeypatch, tmp_path, template.format(p=port))
    assert data["connect"] == f"udpout://127.0.0.1:{port}" and data["verified"]


class _Bridge:
    """Carries bytes between a stream (TCP client or pty master) and the vehicle, which sends to ``udp_port``.

    So the vehicle speaks first, as ArduPilot SITL does on its TCP port and a radio on a serial line.
    """

    def __init__(self) -> None:
        self._udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._udp.bind(("127.0.0.1", 0))
        self.udp_port = self._udp.getsockname()[1]
        self._vehicle = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self.stream_fd: int | None = None
        self.listener: socket.socket | None = None

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._udp, selectors.EVENT_READ, "udp")
        if self.listener is not None:
            sel.register(self.listener, selectors.EVENT_READ, "accept")
        else:
            sel.register(self.stream_fd, selectors.EVENT_READ, "stream")
        client = None
        while not self._stop.is_set():
            for key, _ in sel.select(timeout=0.1):
                try:
                    if key.data == "accept":
                        client, _ = self.listener.accept()
                        self.stream_fd = client.fileno()
                        sel.register(self.stream_fd, selectors.EVENT_READ, "stream")
                    elif key.data == "udp":
                        data, self._vehicle = self._udp.recvfrom(65535)
                        if self.stream_fd is not None:
                            os.write(self.stream_fd, data)
                    else:
                        data = os.read(self.stream_fd, 65535)
                        if not data:
                            sel.unregister(self.stream_fd)
                            self.stream_fd = None
                            continue
                        if self._vehicle is not None:
                            self._udp.sendto(data, self._vehicle)
                except OSError:
                    continue
        sel.close()
        if client is not None:
            client.close()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5.0)
        self._udp.close()


@pytest.mark.parametrize("template", ["tcp:127.0.0.1:{p}", "tcp://127.0.0.1:{p}", "tcpout://127.0.0.1:{p}"])
def test_tcp_forms_reach_the_built_in_vehicle(template, capsys, monkeypatch, tmp_path):
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    tcp_port = listener.getsockname()[1]
    bridge = _Bridge()
    bridge.listener = listener
    try:
        with bridge, SimThread(SimConfig(connect_url=f"udpout://127.0.0.1:{bridge.udp_port}")):
            data, _ = _upload(capsys, monkeypatch, tmp_path, template.format(p=tcp_port))
    finally:
        listener.close()
    assert data["connect"] == f"tcpout://127.0.0.1:{tcp_port}" and data["verified"]


@pytest.mark.parametrize("form", ["{dev}", "{dev},115200", "serial://{dev}:57600"])
def test_serial_forms_reach_the_built_in_vehicle(form, capsys, monkeypatch, tmp_path):
    master, slave = pty.openpty()
    tty.setraw(slave)
    device = os.ttyname(slave)
    bridge = _Bridge()
    bridge.stream_fd = master
    typed = form.format(dev=device)
    try:
        with bridge, SimThread(SimConfig(connect_url=f"udpout://127.0.0.1:{bridge.udp_port}")):
            data, _ = _upload(capsys, monkeypatch, tmp_path, typed)
    finally:
        os.close(slave)
        os.close(master)
    assert data["connect"] == parse_connection(typed).url and data["connect"].startswith(f"serial://{device}:")


def test_missing_serial_device_is_one_line_naming_the_fix(capsys, monkeypatch, tmp_path):
    _write_mission(monkeypatch, tmp_path, line_mission(1))
    code = main(["upload", "m.plan", "--connect", "/dev/ttyACM-not-there", "--baud", "115200"])
    err = capsys.readouterr().err
    assert code == 4 and len(err.strip().splitlines()) == 1
    assert "/dev/ttyACM-not-there does not exist" in err and "plug" in err


def _vehicle_commands():
    """Every command with the shared vehicle-link options (present and future), with a minimal argv."""
    import argparse

    from pso_mission.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    found = []
    for name, parser in sorted(sub.choices.items()):
        options = {o for a in parser._actions for o in a.option_strings}
        if "--connect-timeout" not in options or name in ("plan", "sim"):
            continue
        argv = [name] + ["m.plan" for a in parser._actions if not a.option_strings and a.nargs in (None, 1, "+")]
        if "--user" in options:
            argv += ["--user", "47.3979,8.5457"]
        found.append(argv)
    return found


@pytest.mark.parametrize("argv", _vehicle_commands(), ids=lambda argv: argv[0])
def test_vehicle_commands_say_they_wait_and_give_up_naming_the_fix(argv, capsys, monkeypatch, tmp_path):
    _write_mission(monkeypatch, tmp_path, line_mission(1, metadata=plan_metadata(
        {"lat_deg": 47.3979, "lon_deg": 8.5457, "alt_m": 488.0})))
    port = free_udp_port()
    start = time.monotonic()
    code = main([*argv, "--connect", f"udp:127.0.0.1:{port}", "--connect-timeout", "2"])
    elapsed = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 4
    assert err[0] == f"pso-mission: connecting to udpin://127.0.0.1:{port} (from udp:127.0.0.1:{port})"
    waiting = [line for line in err if "waiting for a vehicle on" in line]
    assert len(waiting) == 1 and f"udpin://127.0.0.1:{port}" in waiting[0] and "2 s" in waiting[0]
    assert err[-1].startswith("pso-mission: error: no autopilot heartbeat") and "within 2 s" in err[-1]
    assert "start the vehicle" in err[-1]
    assert 1.9 < elapsed < 8


def test_tcp_time_out_names_the_tcp_fix(capsys, monkeypatch, tmp_path):
    _write_mission(monkeypatch, tmp_path, line_mission(1))
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = main(["upload", "m.plan", "--connect", f"tcp:127.0.0.1:{port}", "--connect-timeout", "1", "--mavsdk-log", "warn"])
    err = capsys.readouterr().err
    assert code == 4 and "TCP" in err and "sending to" not in err
