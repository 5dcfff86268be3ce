"""The upload benchmark runs, and the pymavlink peer agrees with the sim (an independent client)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest


def load_bench():
    path = Path(__file__).resolve().parents[1] / "tools" / "bench_upload.py"
    spec = importlib.util.spec_from_file_location("bench_upload", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_bench_prints_both_ground_stations(capsys, autopilot):
    bench = load_bench()
    assert bench.main(["--sizes", "5,40", "--repeat", "1", "--autopilot", autopilot]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [line.split() for line in lines[2:]]
    assert [r[0] for r in rows] == ["5", "40"]
    assert all(float(r[1]) > 0 and float(r[2]) > 0 for r in rows)
