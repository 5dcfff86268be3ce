"""Seeded fuzzing of every input reader: only pso-mission's own errors, no hang.

    python tools/fuzz_inputs.py [--cases 10000] [--seed 0]

Each case takes a valid input (scenario JSON, GeoJSON, .plan, .waypoints, LAT,LON
text), mutates it (drop/replace/retype keys, truncate, flip bytes, insert NaN and
huge numbers), feeds it to the reader, and classifies the outcome: accepted,
rejected with a PsoMissionError, or a crash (any other exception) / hang (over the
per-case time limit). Exit status 1 if any case crashed or hung.
"""

from __future__ import annotations

import argparse
import copy
import json
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pso_mission.errors import PsoMissionError  # noqa: E402

WEIRD_VALUES: list[Any] = [None, True, False, 0, -1, 1e308, -1e308, float("nan"), float("inf"), "", "x", [], {}, [1, 2], {"a": 1}, 2**64, "1e3", -0.0]


class Hang(Exception):
    pass


def _alarm(signum, frame):  # pragma: no cover - signal handler
    raise Hang()


def mutate_json(value: Any, rng: np.random.Generator, depth: int = 0) -> Any:
    """A randomly mutated deep copy of a JSON value."""
    value = copy.deepcopy(value)
    if rng.random() < 0.15 or depth > 6:
        return WEIRD_VALUES[rng.integers(len(WEIRD_VALUES))]
    if isinstance(value, dict) and value:
        keys = list(value)
        for _ in range(int(rng.integers(1, 3))):
            key = keys[rng.integers(len(keys))]
            action = rng.integers(4)
            if action == 0:
                value.pop(key, None)
            elif action == 1:
                value[key] = WEIRD_VALUES[rng.integers(len(WEIRD_VALUES))]
            else:
                value[key] = mutate_json(value.get(key), rng, depth + 1)
        return value
    if isinstance(value, list) and value:
        index = int(rng.integers(len(value)))
        action = rng.integers(4)
        if action == 0:
            del value[index]
        elif action == 1:
            value.append(copy.deepcopy(value[index]))
        else:
            value[index] = mutate_json(value[index], rng, depth + 1)
        return value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [value * -1, value * 1e9, float("nan"), 0, value + 1e-9][rng.integers(5)]
    return WEIRD_VALUES[rng.integers(len(WEIRD_VALUES))]


def mutate_text(text: str, rng: np.random.Generator) -> str:
    """Truncate, flip, duplicate or splice characters of a text input."""
    data = bytearray(text.encode("utf-8"))
    action = rng.integers(5)
    if action == 0 and data:
        data = data[: int(rng.integers(len(data)))]
    elif action == 1 and data:
        for _ in range(int(rng.integers(1, 8))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
    elif action == 2 and data:
        i = int(rng.integers(len(data)))
        data[i:i] = data[max(0, i - 40): i]
    elif action == 3:
        data = bytearray(rng.integers(0, 256, int(rng.integers(0, 200))).astype(np.uint8).tobytes())
    else:
        lines = bytes(data).split(b"\n")
        if lines:
            lines.pop(int(rng.integers(len(lines))))
        data = bytearray(b"\n".join(lines))
    return bytes(data).decode("utf-8", errors="replace")


def targets(workdir: Path) -> dict[str, Callable[[np.random.Generator], None]]:
    """Name -> a function that runs one fuzz case (raises whatever the reader raises)."""
    from pso_mission.model.geodesy import parse_lat_lon
    from pso_mission.planning.scenario import load_scenario, scenario_from_dict, scenario_to_dict

    base_scenario = scenario_to_dict(load_scenario("paper-3"))
    scenario_text = json.dumps(base_scenario)
    out: dict[str, Callable[[np.random.Generator], None]] = {}

    def scenario_dict(rng):
        scenario_from_dict(mutate_json(base_scenario, rng))

    def scenario_file(rng):
        path = workdir / "s.json"
        path.write_text(mutate_text(scenario_text, rng), encoding="utf-8", errors="replace")
        load_scenario(path)

    def lat_lon(rng):
        pieces = [str(v) for v in rng.choice(["47.39", "-200", "8.5", "nan", "", "1e400", "x", "91", "-35.3", "149.1"], size=int(rng.integers(0, 5)))]
        parse_lat_lon(",".join(pieces), with_alt=bool(rng.integers(2)))

    out["scenario-json"] = scenario_dict
    out["scenario-file"] = scenario_file
    out["lat-lon"] = lat_lon
    out.update(_optional_targets(workdir))
    return out


def _optional_targets(workdir: Path) -> dict[str, Callable[[np.random.Generator], None]]:
    """Readers of the example files (missions, GeoJSON), when the checkout has examples."""
    from pso_mission.mavlink import files
    from pso_mission.model import geojson

    out: dict[str, Callable[[np.random.Generator], None]] = {}
    examples = sorted((ROOT / "missions").glob("**/*.plan")) + sorted((ROOT / "missions").glob("**/*.waypoints"))
    if examples:
        samples = [(p.suffix, p.read_text()) for p in examples]

        def mission_file(rng):
            suffix, text = samples[int(rng.integers(len(samples)))]
            if suffix == ".plan" and rng.random() < 0.5:
                text = json.dumps(mutate_json(json.loads(text), rng))
            else:
                text = mutate_text(text, rng)
            path = workdir / f"m{suffix}"
            path.write_text(text, encoding="utf-8", errors="replace")
            files.read_mission(path)

        out["mission-file"] = mission_file
    city = sorted((ROOT / "missions").glob("**/*.geojson"))
    if city:
        base = json.loads(city[0].read_text())
        from pso_mission.model.geodesy import GeoPoint

        coords = base["features"][0]["geometry"]["coordinates"]
        while isinstance(coords[0], list):
            coords = coords[0]
        origin = GeoPoint(coords[1], coords[0], 0.0)

        def geojson_file(rng):
            path = workdir / "o.geojson"
            text = json.dumps(mutate_json(base, rng)) if rng.random() < 0.6 else mutate_text(json.dumps(base), rng)
            path.write_text(text, encoding="utf-8", errors="replace")
            geojson.load_obstacles(path, origin)

        out["geojson"] = geojson_file
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--case-timeout-s", type=int, default=5)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    counts: dict[str, Counter] = {}
    failures: list[str] = []
    signal.signal(signal.SIGALRM, _alarm)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        runners = targets(Path(tmp))
        names = sorted(runners)
        for case in range(args.cases):
            name = names[case % len(names)]
            counter = counts.setdefault(name, Counter())
            signal.alarm(args.case_timeout_s)
            try:
                runners[name](rng)
                counter["accepted"] += 1
            except PsoMissionError:
                counter["rejected"] += 1
            except Hang:
                counter["HUNG"] += 1
                failures.append(f"case {case} ({name}): hung over {args.case_timeout_s} s")
            except Exception:  # noqa: BLE001 - the point is to catch everything else
                counter["CRASHED"] += 1
                failures.append(f"case {case} ({name}): {traceback.format_exc(limit=3).strip().splitlines()[-1]}")
            finally:
                signal.alarm(0)
    elapsed = time.perf_counter() - t0
    print(f"fuzzed {args.cases} cases (seed {args.seed}) in {elapsed:.1f} s")
    print(f"{'reader':16}{'cases':>8}{'accepted':>10}{'rejected':>10}{'crashed':>9}{'hung':>6}")
    for name in sorted(counts):
        c = counts[name]
        total = sum(c.values())
        print(f"{name:16}{total:>8}{c['accepted']:>10}{c['rejected']:>10}{c['CRASHED']:>9}{c['HUNG']:>6}")
    for line in failures[:20]:
        print("  " + line)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
