#!/usr/bin/env python3
"""CiA 402 drives (cyclic synchronous torque) whose CANopen stack is the Python `canopen`
package, on a cannelloni CAN-over-UDP socket: an implementation independent of Cohort's for
the interoperability test (tests/interop.rs) to run our master against. Our own code is only
the bus (cannelloni_bus.py) and the drive application (cia402_drive.py, dictionary in
cia402_od.py).

Usage: canopen_drives.py --bind HOST:PORT --peer HOST:PORT [--nodes 1,2] [--duration S]
                         [--report out.json] [--rated-torque N·m] [--counts-per-rev N]
                         [--inertia kg·m²] [--damping N·m·s/rad]
Prints `canopen drives ready ...` once booted (boot-up sent, pre-operational), runs until
--duration, SIGTERM or Ctrl-C, then writes the report (JSON: per node the final NMT and power
state, SYNCs, RPDOs, TPDOs and EMCYs counted, whether 0x1016:01 was cleared; the longest a
packet waited in the socket before the drives took it, `lag_max_ms`: Python answering more
nodes than it keeps up with shows there) to --report, or to stdout without one.
"""
import argparse
import json
import signal
import sys
import time
from importlib.metadata import version

sys.dont_write_bytecode = True  # no __pycache__ beside the test's sources
import canopen  # noqa: E402

from cannelloni_bus import CannelloniBus  # noqa: E402
from cia402_drive import Drive  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bind", required=True)
    ap.add_argument("--peer", required=True)
    ap.add_argument("--nodes", default="1,2")
    ap.add_argument("--duration", type=float)
    ap.add_argument("--report")
    ap.add_argument("--rated-torque", type=float, default=20.0)
    ap.add_argument("--counts-per-rev", type=int, default=1 << 20)
    ap.add_argument("--inertia", type=float, default=0.05)
    ap.add_argument("--damping", type=float, default=0.1)
    a = ap.parse_args()
    nodes = [int(n) for n in a.nodes.split(",")]

    # The package produces each node's heartbeat from a thread of its own; with the main thread
    # busy answering SYNCs, each would wait out the interpreter's 5 ms switch interval for the
    # GIL, one after the other: eight nodes' heartbeats came 40 ms late, past the master's 30 ms.
    sys.setswitchinterval(0.0002)
    bus = CannelloniBus(bind=a.bind, peer=a.peer)
    network = canopen.Network(bus)
    drives = [Drive(network, n, round(a.rated_torque * 1000), a.counts_per_rev, a.inertia, a.damping) for n in nodes]
    stop = []
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda *_: stop.append(1))
    errors = []
    with bus.batch():
        for d in drives:
            d.boot()
    print(f"canopen drives ready: nodes {a.nodes} on {a.bind}, master at {a.peer}", flush=True)
    t0 = time.time()
    end = t0 + a.duration if a.duration else float("inf")
    stamp, lag_max = None, 0.0
    while not stop and time.time() < end:
        msg = bus.recv(timeout=0.002)
        if msg is None:  # the socket is empty: nothing queued can still refresh a heartbeat
            now = time.time()
            for d in drives:
                d.check_consumer(now)
            continue
        if msg.timestamp != stamp:  # the next packet: the drives' clock is its arrival time
            stamp = msg.timestamp
            lag_max = max(lag_max, time.time() - stamp)
            for d in drives:
                d.check_consumer(stamp)
        try:
            with bus.batch():  # what answers one frame (every node's TPDOs at SYNC) is one packet
                dispatch(network, drives, msg)
        except Exception as e:  # a bug in the drive application: reported, not hidden
            if len(errors) < 10:
                errors.append(f"{type(e).__name__}: {e}")
    for d in drives:
        d.node.nmt.stop_heartbeat()
    report = dict(
        device="canopen drives", canopen=version("canopen"), python_can=version("python-can"),
        bind=a.bind, peer=a.peer, ran_s=round(time.time() - t0, 3), lag_max_ms=round(lag_max * 1000.0, 3),
        packets_received=bus.packets_received, packets_sent=bus.packets_sent,
        frames_received=bus.frames_received, frames_sent=bus.frames_sent,
        malformed=bus.malformed, foreign=bus.foreign, send_errors=bus.send_errors,
        errors=errors, drives=[d.report() for d in drives],
    )
    bus.shutdown()
    text = json.dumps(report, indent=1)
    if a.report:
        with open(a.report, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 1 if errors else 0


def dispatch(network, drives, msg):
    if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
        return
    if 0x701 <= msg.arbitration_id <= 0x77F:
        for d in drives:
            d.on_heartbeat(msg.arbitration_id - 0x700, msg.timestamp)
    network.notify(msg.arbitration_id, msg.data, msg.timestamp)


if __name__ == "__main__":
    sys.exit(main())
