#!/usr/bin/env python3
"""An independent Net F/T client checks `cohort device netft`, our simulated sensor: the
published `pynetft` package (a Python front end to the C++ netft-cpp core) discovers the
calibration from the sensor's web page (/netftapi2.xml), starts RDT streaming on UDP and
converts counts itself. Every record must carry the wrench the simulator was given, in the
calibration's counts, with status 0 and sequence numbers that only grow; after a bias request
(RDT 0x0042) the load reads zero.

Usage: netft_client.py HOST RDT_PORT HTTP_PORT --wrench=Fx,Fy,Fz,Tx,Ty,Tz
       --counts-per-force N --counts-per-torque N [--records N]
Prints one `netft client: ...` line and exits 0, or names each mismatch and exits 1.
"""
import argparse
import sys
from importlib.metadata import version

import pynetft


def take(client, n):
    out = []
    for s in client.samples(timeout=2.0):
        out.append(s)
        if len(out) >= n:
            break
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("host")
    ap.add_argument("rdt_port", type=int)
    ap.add_argument("http_port", type=int)
    ap.add_argument("--wrench", required=True)
    ap.add_argument("--counts-per-force", type=float, required=True)
    ap.add_argument("--counts-per-torque", type=float, required=True)
    ap.add_argument("--records", type=int, default=500)
    a = ap.parse_args()
    wrench = [float(v) for v in a.wrench.split(",")]
    cpu = [a.counts_per_force] * 3 + [a.counts_per_torque] * 3
    want_raw = tuple(round(w * c) for w, c in zip(wrench, cpu))
    bad = []
    cfg = pynetft.Config(sensor_host=a.host, rdt_port=a.rdt_port, http_port=a.http_port, receive_timeout=0.5)
    client = pynetft.Client(cfg, queue_size=4 * a.records)
    client.start()
    try:
        if not client.wait_for_first_sample(5.0):
            print(f"netft client: no record within 5 s: {client.health()}")
            return 1
        cal = client.health().sensor_configuration
        if cal is None or cal.source != pynetft.CalibrationSource.SENSOR:
            bad.append(f"calibration not read from the sensor: {cal}")
        else:
            c = cal.calibration
            got = (c.counts_per_force_unit, c.counts_per_torque_unit, c.force_unit.value, c.torque_unit.value)
            if got != (a.counts_per_force, a.counts_per_torque, "N", "N-m"):
                bad.append(f"calibration {got}, want ({a.counts_per_force}, {a.counts_per_torque}, 'N', 'N-m')")
        samples = take(client, a.records)
        last = None
        for s in samples:
            if s.status != 0:
                bad.append(f"record {s.rdt_sequence}: status 0x{s.status:08X}")
            if tuple(s.raw_wrench) != want_raw:
                bad.append(f"record {s.rdt_sequence}: counts {s.raw_wrench}, want {want_raw}")
            if any(abs(g - w) > 1.0 / c for g, w, c in zip(s.wrench, wrench, cpu)):
                bad.append(f"record {s.rdt_sequence}: wrench {s.wrench}, want {wrench}")
            if last is not None and (s.rdt_sequence <= last.rdt_sequence or s.ft_sequence <= last.ft_sequence):
                bad.append(f"sequence went back: {last.rdt_sequence}/{last.ft_sequence} → {s.rdt_sequence}/{s.ft_sequence}")
            last = s
        # The sensor's own tare: records after the bias request read zero load.
        client.bias()
        after = [s for s in take(client, 200) if s.raw_wrench == (0,) * 6]
        if not after:
            bad.append("no zero-load record after the bias request")
        h = client.health()
        for name in ("lost_count", "duplicate_count", "out_of_order_count", "malformed_count", "device_error_count"):
            if getattr(h, name):
                bad.append(f"{name} = {getattr(h, name)}")
    finally:
        client.stop()
    for b in bad[:20]:
        print(f"netft client: {b}")
    if bad:
        return 1
    print(f"netft client: pynetft {version('pynetft')} read {len(samples)} records matching {wrench} at "
          f"{a.counts_per_force:g} / {a.counts_per_torque:g} counts per N / N·m, sequence up to "
          f"{last.rdt_sequence}, {len(after)} zero-load records after the bias; lost 0, malformed 0")
    return 0


if __name__ == "__main__":
    sys.exit(main())
