#!/usr/bin/env python3
"""Upload over a lossy link: how many verify, fail cleanly, or falsely succeed (issue #12).

Each upload goes to a fresh vehicle behind a loopback relay that drops a seeded share of
the datagrams each way; afterwards the vehicle itself is asked what it holds (the
built-in vehicle's store, or a lossless download from a real SITL). Prints one row per
loss rate: uploads, verified, clean failures, false successes, mean time per verified
upload. The peer in the same run is the same link without the quiet wait after an
unacknowledged upload (``--peer``), which shows what that wait costs and guards.

    python tools/bench_lossy_upload.py [--uploads 200] [--rates 0.1,0.2,0.3] [--autopilot px4|ardupilot]
                                       [--mission-timeout 1.0] [--peer] [--seed 0]
    # the same relay in front of a real SITL (one simulator for all uploads; run it under the SITL lock):
    python tools/bench_lossy_upload.py --sitl ardupilot --binary .../arducopter --uploads 20
    python tools/bench_lossy_upload.py --sitl px4 --px4-dir .../build/px4_sitl_default --uploads 20

With a SITL, each upload first puts a different 6-item mission on the vehicle over a
clean link, and afterwards a clean download (after the vehicle's own receive time-out)
is the judge, so a partial or failed upload cannot pass for a success.

``--mission-timeout`` shortens the built-in vehicle's stalled-upload time-out (default
the autopilot's own, 5 s PX4 / 8 s ArduPilot) and tells the link the same, as the tests do.
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pso_mission.mavlink.mission import Autopilot  # noqa: E402
from pso_mission.sim import SimConfig  # noqa: E402
from pso_mission.sim.trials import line_mission, sim_upload_trial, summarize_trials  # noqa: E402
from pso_mission.vehicle import LinkOptions, quiet_mavsdk  # noqa: E402
from pso_mission.vehicle.link import QUIET_MARGIN_S  # noqa: E402


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sweep(label: str, autopilot: Autopilot, rates, uploads: int, seed0: int, options: LinkOptions, sim: SimConfig):
    mission = line_mission(20)  # 23 items, as in the issue
    rows = []
    for rate in rates:
        trials = []
        start = time.monotonic()
        for k in range(uploads):
            trials.append(
                sim_upload_trial(
                    mission, autopilot=autopilot, drop_fraction=rate, seed=seed0 + 1000 * round(rate * 100) + k,
                    options=options, ground_port=free_port(), sim_config=sim,
                )
            )
        summary = summarize_trials(trials)
        summary.update(rate=rate, label=label, wall_s=time.monotonic() - start)
        rows.append(summary)
        print_row(summary, flush=True)
        print_failures(trials)
    return rows


def print_failures(trials) -> None:
    """The clean failures' reasons (first 100 characters), most common first."""
    from collections import Counter

    reasons = Counter((t.error or "")[:100] for t in trials if not t.verified)
    for reason, n in reasons.most_common(3):
        print(f"    {n} x {reason}", flush=True)


def start_sitl(kind: str, args, workdir: Path, vehicle_port: int):
    """Start ArduCopter or PX4 SITL sending to the relay's vehicle port; the process."""
    import os
    import subprocess

    if kind == "ardupilot":
        binary = Path(args.binary).resolve()
        defaults = binary.parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
        cmd = [str(binary), "--model", "quad", "--speedup", "5", "-w", "--defaults", str(defaults),
               "--home", "47.397742,8.545594,488,0", "--serial0", f"udpclient:127.0.0.1:{vehicle_port}",
               "--serial1", "none", "--serial2", "none", "-I", "7"]
        return subprocess.Popen(cmd, cwd=workdir, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    build = Path(args.px4_dir).resolve()
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIM_SPEED_FACTOR="5")
    return subprocess.Popen([str(build / "bin" / "px4"), "-d", str(build / "etc"), "-w", str(workdir / "px4")],
                            cwd=build, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def sitl_sweep(kind: str, args, rates, uploads: int, seed0: int):
    import signal
    import tempfile

    from pso_mission.sim.relay import LossyRelay
    from pso_mission.sim.trials import sitl_upload_trial

    autopilot = Autopilot(kind)
    mission, decoy = line_mission(20), line_mission(3, spacing_deg=1e-4, alt_m=12.0)
    ground_port = free_port()
    # PX4 SITL sends to 14540; ArduPilot to the port it is given.
    vehicle_port = 14540 if kind == "px4" else 0
    options = LinkOptions(retries=args.retries, connect_timeout_s=60.0, transfer_timeout_s=60.0)
    clean = LinkOptions(retries=10, connect_timeout_s=60.0, transfer_timeout_s=60.0)
    rows = []
    with tempfile.TemporaryDirectory() as tmp, LossyRelay(ground_port, 0.0, 0, vehicle_port=vehicle_port) as relay:
        proc = start_sitl(kind, args, Path(tmp), relay.vehicle_port)
        try:
            url = f"udpin://127.0.0.1:{ground_port}"
            # Wait until the vehicle accepts uploads (ArduPilot answers NO_SPACE while booting).
            deadline = time.monotonic() + 120
            from pso_mission.errors import VehicleError
            from pso_mission.vehicle import upload_mission

            while True:
                try:
                    upload_mission(url, decoy, options=clean)
                    break
                except VehicleError:
                    if time.monotonic() > deadline:
                        raise
                    time.sleep(2)
            for rate in rates:
                trials, start = [], time.monotonic()
                for k in range(uploads):
                    trials.append(sitl_upload_trial(
                        mission, decoy, autopilot=autopilot, relay=relay, drop_fraction=rate,
                        seed=seed0 + 1000 * round(rate * 100) + k, ground_url=url, options=options,
                        clean_options=clean,
                    ))
                summary = summarize_trials(trials)
                summary.update(rate=rate, label=f"{kind} SITL", wall_s=time.monotonic() - start)
                rows.append(summary)
                print_row(summary, flush=True)
                print_failures(trials)
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(15)
            except Exception:
                proc.kill()
    return rows


def print_header() -> None:
    print(f"{'link':<22} {'loss/way':>8} {'uploads':>8} {'verified':>9} {'clean fail':>10} {'false succ':>10} {'mean s/verified':>16}")


def print_row(r, flush=False) -> None:
    share = 100.0 * r["verified"] / r["uploads"] if r["uploads"] else float("nan")
    print(
        f"{r['label']:<22} {100 * r['rate']:>7.0f}% {r['uploads']:>8d} {r['verified']:>5d} ({share:4.1f}%)"
        f" {r['clean_failures']:>6d} {r['false_successes']:>10d} {r['mean_verified_s']:>16.2f}",
        flush=flush,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uploads", type=int, default=200)
    ap.add_argument("--rates", default="0.1,0.2,0.3")
    ap.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    ap.add_argument("--mission-timeout", type=float, default=1.0, metavar="S",
                    help="the built-in vehicle's stalled-upload time-out, told to the link too (default 1)")
    ap.add_argument("--message-timeout", type=float, default=0.1, metavar="S",
                    help="MAVSDK's resend time-out on both sides (default 0.1; MAVSDK's own is 0.5)")
    ap.add_argument("--retries", type=int, default=LinkOptions().retries)
    ap.add_argument("--peer", action="store_true", help="also run the link without the quiet wait")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sitl", choices=["px4", "ardupilot"], help="a real SITL behind the relay instead of the built-in vehicle")
    ap.add_argument("--binary", help="the arducopter SITL binary (--sitl ardupilot)")
    ap.add_argument("--px4-dir", help="PX4's build/px4_sitl_default folder (--sitl px4)")
    args = ap.parse_args(argv)
    quiet_mavsdk("ERROR")
    rates = [float(r) for r in args.rates.split(",")]
    if args.sitl:
        print(f"{args.uploads} uploads of a 23-item mission per rate, {args.sitl} SITL (speed-up 5), the link's "
              f"defaults ({args.retries} attempts, the autopilot's own time-outs)")
        print_header()
        rows = sitl_sweep(args.sitl, args, rates, args.uploads, args.seed)
        print()
        print_header()
        for r in rows:
            print_row(r)
        return 0
    autopilot = Autopilot(args.autopilot)
    sim = SimConfig(message_timeout_s=args.message_timeout, mission_timeout_s=args.mission_timeout,
                    mission_retry_s=args.message_timeout / 2)
    ours = LinkOptions(retries=args.retries, retry_delay_s=0.2, message_timeout_s=args.message_timeout,
                       transfer_timeout_s=30.0, vehicle_timeout_s=args.mission_timeout)
    print(f"{args.uploads} uploads of a 23-item mission per rate, built-in {autopilot.value} vehicle, "
          f"vehicle time-out {args.mission_timeout:g} s, MAVSDK message time-out {args.message_timeout:g} s, "
          f"{args.retries} attempts")
    print_header()
    rows = sweep("pso-mission", autopilot, rates, args.uploads, args.seed, ours, sim)
    if args.peer:
        from dataclasses import replace

        peer = replace(ours, vehicle_timeout_s=-QUIET_MARGIN_S)  # quiet wait of 0 s
        rows += sweep("no quiet wait (peer)", autopilot, rates, args.uploads, args.seed, peer, sim)
    print()
    print_header()
    for r in rows:
        print_row(r)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
