"""The command stream's worst gap while run-hardware logs a flood of events.

    .venv/bin/python bench/log_flood_gap.py [--duration 7] [--flood 3] [--rates 1000 5000]

Three processes on a loopback udpm bus (a port of its own): this one runs the real
run-hardware loop (`hardware_loop.run_on_robot`, ball PD controller, real time); a robot
process publishes status and wrench at 100 Hz and the ball at 4 Hz, and floods for
--flood s from 2 s after its start; a listener process stamps every twist command on
arrival (time.monotonic, shared by the processes). Rows, each one run:
- peer: no flood (the same loop and log, no events), and the same without the loop's
  extra bus poll (hardware_loop.LCM_POLL_PERIOD; steps only at the loop's own events);
- `ball out_of_range R/s, all listed`: out-of-range ball messages at R/s with no
  folding (every event written to the log one by one): the writer under load (the
  log's events per second are printed: the target load is 1,000/s);
- `status out_of_range R/s, folded`: out-of-range statuses at R/s with the default
  EventFolder (issue 12 item 7: 5,000/s must not starve the command stream), with and
  without the extra poll (without it most good statuses are lost in transport).
For the flood window: the worst gap between consecutive commands (target < 20 ms; the
robot's command timeout is 100 ms), the command rate (200 Hz sent), the events the log
holds per second (listed; with the folded ones counted), and the loop's lag behind real time
at the last decision (wall-clock span of the decisions minus their controller-clock
span). A status flood stops the robot (every bad status invalidates
the status: zero twists) but the commands must still flow.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def robot(url: str, channel: str, rate: float, flood_at: float, flood: float, out: Path) -> None:
    """Publishes like the robot, floods `channel` with out-of-range messages at `rate`/s
    from flood_at s to flood_at + flood s after its start; runs until SIGTERM."""
    from pydrake.lcm import DrakeLcm

    from drake_phri.hardware import lcm_messages as m

    lcm = DrakeLcm(url)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    start = time.monotonic()
    tick, bad, utime_bad = 0, 0, 0
    times = {"flood_start": start + flood_at, "flood_end": start + flood_at + flood}
    while not stop["now"]:
        now = time.monotonic()
        if now >= start + tick * 0.01:  # 100 Hz status and wrench, 4 Hz ball
            utime = int((now - start) * 1e6) + 1
            lcm.Publish("PHRI_ROBOT_STATUS", m.encode_robot_status(utime, [0.8, 0.95, 0.0]))
            lcm.Publish("PHRI_WRIST_WRENCH", m.encode_wrist_wrench(utime, [0, 1.5, 0, 0, 0, -10]))
            if tick % 25 == 0:
                lcm.Publish("PHRI_BALL_MEASUREMENT", m.encode_ball_measurement(utime, [0.4, 0, 1]))
            tick += 1
        if rate > 0 and times["flood_start"] <= now < times["flood_end"]:
            due = int((now - times["flood_start"]) * rate)
            while bad < due:  # catch up: as many as are due
                utime_bad = max(utime_bad + 1, int((now - start) * 1e6) + 2)
                if channel == "PHRI_ROBOT_STATUS":
                    data = m.encode_robot_status(utime_bad, [0.8, 7.0, 0.0])
                else:
                    data = m.encode_ball_measurement(utime_bad, [3.0, 0.0, 1.0])
                lcm.Publish(channel, data)
                bad += 1
        time.sleep(0.0001)
    times["bad"] = bad
    out.write_text(json.dumps(times))


def listener(url: str, out: Path) -> None:
    """Stamps every command on arrival (time.monotonic) until SIGTERM."""
    from pydrake.lcm import DrakeLcm

    lcm = DrakeLcm(url)
    stamps: list[float] = []
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    lcm.Subscribe("PHRI_EE_TWIST_COMMAND", lambda data: stamps.append(time.monotonic()))
    while not stop["now"]:
        lcm.HandleSubscriptions(50)
    np.save(out, np.array(stamps))


def _spawn(*args: str) -> subprocess.Popen:
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="lcm:meshcat", OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, __file__, *args], env=env, cwd=REPO)


def one_run(url: str, channel: str, rate: float, listed: bool, poll: bool, args, tmp: Path) -> dict:
    from pydrake.lcm import DrakeLcm

    from drake_phri.hardware.decision_log import DecisionLog, load_hardware_log
    from drake_phri.hardware.event_folder import EventFolder
    from drake_phri.hardware.hardware_loop import LCM_POLL_PERIOD, run_on_robot
    from drake_phri.station.policy_side import make_controller
    from drake_phri.station.scenario import load_scenario

    scenario = load_scenario(REPO / "diagrams" / "hardware_pr2.yaml")
    scenario.lcm.url = url
    robot_out, stamps_out = tmp / "robot.json", tmp / "stamps.npy"
    listen = _spawn("--role", "listener", "--url", url, "--out", str(stamps_out))
    bot = _spawn(
        "--role", "robot", "--url", url, "--channel", channel, "--rate", str(rate),
        "--flood-at", "2.0", "--flood", str(args.flood), "--out", str(robot_out),
    )  # fmt: skip
    log = DecisionLog(tmp / "hw.npz", {"source": "bench"})
    folder = EventFolder(per_window=float("inf")) if listed else None
    try:
        wall, cpu = time.monotonic(), time.process_time()
        result = run_on_robot(
            scenario, make_controller("ball_pd", scenario), DrakeLcm(url), log, args.duration,
            folder=folder, poll_period=LCM_POLL_PERIOD if poll else 0.0,
        )  # fmt: skip
        wall, cpu = time.monotonic() - wall, time.process_time() - cpu
    finally:
        for process in (bot, listen):
            process.send_signal(signal.SIGTERM)
            process.wait(timeout=30)
    times = json.loads(robot_out.read_text())
    stamps = np.load(stamps_out)
    arrays, meta = load_hardware_log(tmp / "hw.npz")
    wall_t, t = arrays["wall_time"], arrays["t"]
    window = (stamps >= times["flood_start"]) & (stamps < times["flood_end"])
    inside = stamps[window]
    gaps = np.diff(inside) if len(inside) > 1 else np.array([np.inf])
    # events the log holds for the flood (everything but the safety filter's)
    events = meta["events"]
    listed_n = sum(1 for e in events if e["reason"] != "folded")
    folded_n = sum(e.get("count", 0) for e in events if e["reason"] == "folded")
    return {
        "outcome": result.outcome,
        "bad_sent": times["bad"],
        "worst_gap_ms": 1e3 * float(gaps.max()),
        "rate_hz": len(inside) / args.flood if rate > 0 else len(stamps) / max(wall, 1e-9),
        "worst_gap_all_ms": 1e3 * float(np.diff(stamps[stamps > stamps[0] + 0.5]).max()),
        "listed_per_s": listed_n / args.flood if rate > 0 else listed_n / args.duration,
        "with_folded_per_s": (listed_n + folded_n) / (args.flood if rate > 0 else args.duration),
        "lag_s": float((wall_t[-1] - wall_t[0]) - (t[-1] - t[0])),  # behind real time
        "dropped": meta.get("log_dropped", {}),
        "cpu_pct": 100.0 * cpu / wall,  # this process (the loop and the log writer)
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("bench", "robot", "listener"), default="bench")
    parser.add_argument("--url", default="")
    parser.add_argument("--channel", default="PHRI_ROBOT_STATUS")
    parser.add_argument("--rate", type=float, default=0.0)
    parser.add_argument("--flood-at", type=float, default=2.0)
    parser.add_argument("--flood", type=float, default=3.0, help="s of flood per run")
    parser.add_argument("--duration", type=float, default=7.0, help="s per run")
    parser.add_argument(
        "--rates",
        type=float,
        nargs=2,
        default=(1500.0, 5000.0),
        help="ball flood (all listed) and status flood (folded), per s",
    )
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    if args.role == "robot":
        return robot(args.url, args.channel, args.rate, args.flood_at, args.flood, args.out)
    if args.role == "listener":
        return listener(args.url, args.out)
    import logging

    logging.disable(logging.WARNING)  # the receiver's warnings are not what is measured
    url = f"udpm://239.241.129.92:{21000 + os.getpid() % 1000}?ttl=0"
    ball, status = args.rates
    runs = [
        ("peer: no flood", "PHRI_ROBOT_STATUS", 0.0, False, True),
        ("no flood, no extra poll", "PHRI_ROBOT_STATUS", 0.0, False, False),
        (f"ball out_of_range {ball:g}/s, all listed", "PHRI_BALL_MEASUREMENT", ball, True, True),
        (f"status out_of_range {status:g}/s, folded", "PHRI_ROBOT_STATUS", status, False, True),
        (f"status {status:g}/s, folded, no extra poll", "PHRI_ROBOT_STATUS", status, False, False),
    ]  # fmt: skip
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {url}")
    header = (
        f"{'run':40s} {'exit':>6s} {'sent':>6s} {'gap ms':>7s} {'gap/peer':>8s} "
        f"{'cmd Hz':>7s} {'listed/s':>8s} {'+folded/s':>9s} {'lag s':>6s} {'CPU %':>6s}  dropped"
    )
    print(header)
    peer_gap = None
    for name, channel, rate, listed, poll in runs:
        with tempfile.TemporaryDirectory() as tmp:
            r = one_run(url, channel, rate, listed, poll, args, Path(tmp))
        gap = r["worst_gap_ms"] if rate > 0 else r["worst_gap_all_ms"]
        peer_gap = peer_gap or gap
        print(
            f"{name:40s} {r['outcome']:>6s} {r['bad_sent']:6d} {gap:7.1f} {gap / peer_gap:8.2f} "
            f"{r['rate_hz']:7.1f} {r['listed_per_s']:8.0f} {r['with_folded_per_s']:9.0f} "
            f"{r['lag_s']:6.2f} {r['cpu_pct']:6.1f}  {r['dropped'] or '-'}",
            flush=True,
        )
    print(
        "gap: worst interval between commands arriving at the listener during the flood "
        "(peer: over the whole run after 0.5 s); target < 20 ms. CPU %: this process"
    )


if __name__ == "__main__":
    main()
