#!/usr/bin/env python3
"""A fake ATI Net F/T written from ATI's published interface description (Net F/T manual:
RDT over UDP port 49152, READCALINFO over TCP port 49151), independent of Cohort's simulated
sensor, so the interoperability test (tests/interop.rs) can have our IO process read a sensor
it did not write.

RDT: 8-byte requests, all big-endian: header 0x1234, command u16, sample count u32 (0: until
stopped). Commands: 0x0000 stop, 0x0002 start real-time (one record per datagram), 0x0003
start buffered (--buffered records per datagram), 0x0004 multi-unit (streamed as real-time),
0x0041 reset latch, 0x0042 set bias (later records have the current load removed). Records:
36 bytes, big-endian: rdt_sequence u32 (1 at each start), ft_sequence u32 (internal samples,
7000 per second), status u32, Fx Fy Fz Tx Ty Tz i32 counts. The stream goes to whoever sent
the last start, from the RDT socket itself.
READCALINFO: a 20-byte request whose byte 0 is 1; a 24-byte answer: header 0x1234 u16, force
unit u8 (2 = N), torque unit u8 (3 = N·m), counts per force u32, counts per torque u32, six
u16 scale factors.

Usage: netft_sensor.py --bind HOST:PORT [--calinfo HOST:PORT] [--rate HZ] [--buffered N]
       [--wrench=Fx,Fy,Fz,Tx,Ty,Tz] [--counts-per-force N] [--counts-per-torque N]
       [--duration S] [--report out.json]
Prints `netft sensor ready ...`, serves until --duration / SIGTERM, then writes a JSON report
(requests, starts, stops, biases, records and datagrams sent, calibration requests, owner).
"""
import argparse
import json
import signal
import socket
import struct
import sys
import threading
import time


def addr(text):
    host, port = text.rsplit(":", 1)
    return host, int(port)


class Sensor:
    def __init__(self, a):
        self.a = a
        self.counts = [round(v * (a.counts_per_force if i < 3 else a.counts_per_torque))
                       for i, v in enumerate(a.wrench)]
        self.bias = [0] * 6
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind(addr(a.bind))
        self.udp.settimeout(0.05)
        self.lock = threading.Lock()
        self.owner, self.per_datagram, self.remaining, self.seq = None, 1, 0, 0
        self.t0 = time.monotonic()
        self.stats = dict(requests=0, bad_requests=0, starts=0, stops=0, biases=0, latch_resets=0,
                          records_sent=0, datagrams_sent=0, calinfo_requests=0, owner=None)
        self.done = threading.Event()

    def serve_rdt(self):
        while not self.done.is_set():
            try:
                req, src = self.udp.recvfrom(64)
            except (socket.timeout, InterruptedError):
                continue
            except OSError:
                continue
            self.stats["requests"] += 1
            if len(req) < 8 or struct.unpack_from(">H", req)[0] != 0x1234:
                self.stats["bad_requests"] += 1
                continue
            _, cmd, count = struct.unpack_from(">HHI", req)
            with self.lock:
                if cmd in (0x0002, 0x0003, 0x0004):
                    self.owner, self.seq, self.remaining = src, 0, count or -1
                    self.per_datagram = self.a.buffered if cmd == 0x0003 else 1
                    self.stats["starts"] += 1
                    self.stats["owner"] = f"{src[0]}:{src[1]}"
                elif cmd == 0x0000:
                    self.owner = None
                    self.stats["stops"] += 1
                elif cmd == 0x0042:
                    self.bias = list(self.counts)
                    self.stats["biases"] += 1
                elif cmd == 0x0041:
                    self.stats["latch_resets"] += 1
                else:
                    self.stats["bad_requests"] += 1

    def record(self):
        self.seq += 1
        ft = int((time.monotonic() - self.t0) * 7000) & 0xFFFF_FFFF
        values = [c - b for c, b in zip(self.counts, self.bias)]
        return struct.pack(">III6i", self.seq, ft, 0, *values)

    def stream(self):
        period, next_at = 1.0 / self.a.rate, time.monotonic()
        while not self.done.is_set():
            next_at += period
            delay = next_at - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -100 * period:
                next_at = time.monotonic()  # far behind: re-anchor instead of bursting
            with self.lock:
                if self.owner is None or self.remaining == 0:
                    continue
                n = self.per_datagram if self.remaining < 0 else min(self.per_datagram, self.remaining)
                data = b"".join(self.record() for _ in range(n))
                if self.remaining > 0:
                    self.remaining -= n
                owner = self.owner
            try:
                self.udp.sendto(data, owner)
                self.stats["records_sent"] += n
                self.stats["datagrams_sent"] += 1
            except OSError:
                pass

    def serve_calinfo(self, bind):
        srv = socket.create_server(addr(bind))
        srv.settimeout(0.1)
        while not self.done.is_set():
            try:
                conn, _ = srv.accept()
            except socket.timeout:
                continue
            with conn:
                conn.settimeout(1.0)
                try:
                    while True:
                        req = b""
                        while len(req) < 20:
                            chunk = conn.recv(20 - len(req))
                            if not chunk:
                                raise ConnectionError
                            req += chunk
                        if req[0] != 1:
                            break
                        self.stats["calinfo_requests"] += 1
                        conn.sendall(struct.pack(">HBBII6H", 0x1234, 2, 3, round(self.a.counts_per_force),
                                                 round(self.a.counts_per_torque), *[1] * 6))
                except (ConnectionError, OSError):
                    pass
        srv.close()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bind", required=True)
    ap.add_argument("--calinfo")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--buffered", type=int, default=4)
    ap.add_argument("--wrench", default="0,0,0,0,0,0")
    ap.add_argument("--counts-per-force", type=float, default=1e6)
    ap.add_argument("--counts-per-torque", type=float, default=1e6)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--report")
    a = ap.parse_args()
    a.wrench = [float(v) for v in a.wrench.split(",")]
    if len(a.wrench) != 6 or not 1 <= a.rate <= 7000:
        ap.error("--wrench needs 6 values and --rate 1-7000")
    s = Sensor(a)
    threads = [threading.Thread(target=s.serve_rdt, daemon=True), threading.Thread(target=s.stream, daemon=True)]
    if a.calinfo:
        threads.append(threading.Thread(target=s.serve_calinfo, args=(a.calinfo,), daemon=True))
    for t in threads:
        t.start()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: s.done.set())
    print(f"netft sensor ready: RDT on {a.bind}, READCALINFO on {a.calinfo}", flush=True)
    s.done.wait(a.duration)
    s.done.set()
    for t in threads:
        t.join(1.0)
    text = json.dumps(s.stats, indent=1)
    if a.report:
        with open(a.report, "w") as f:
            f.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
