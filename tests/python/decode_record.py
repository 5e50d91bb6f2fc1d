#!/usr/bin/env python3
"""Decodes a Cohort record with the independent Python `mcap` reader and its ROS 2 decoder
(`mcap-ros2-support`), and checks every value against the run's record.csv, bit for bit.

Usage: decode_record.py RUN_DIR. Prints one line `decoded ...` and exits 0, or names the first
difference and exits 1.
"""
import csv
import math
import struct
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def flatten(prefix, msg, out):
    """A decoded message as flat `group.path` / `name[k]` columns, as the CSV names them."""
    for field in msg.__slots__:
        value = getattr(msg, field)
        name = f"{prefix}.{field}"
        if isinstance(value, float):
            out[name] = value
        elif isinstance(value, (list, tuple)):
            for k, v in enumerate(value):
                out[f"{name}[{k}]"] = v
        else:
            flatten(name, value, out)


def same(a, b):
    return (math.isnan(a) and math.isnan(b)) or struct.pack("<d", a) == struct.pack("<d", b)


def main(run):
    with open(f"{run}/record.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], rows[1:]
    want = [dict(zip(header, map(float, r))) for r in rows]
    seen = {}
    scene = tf = 0
    entity_ids = set()
    with open(f"{run}/record.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is None:
            print("record.mcap has no summary (not finished)")
            return 1
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                print(f"{channel.topic}: {schema.encoding}/{channel.message_encoding}, not ros2msg/cdr")
                return 1
            if channel.topic == "/scene":
                scene += 1
                entity_ids.update(e.id for e in decoded.entities)
                continue
            if channel.topic == "/tf":
                tf += 1
                continue
            group = channel.topic.lstrip("/")
            flat = {}
            flatten(group, decoded, flat)
            row = seen.get(channel.topic, 0)
            seen[channel.topic] = row + 1
            if row >= len(want):
                print(f"{channel.topic}: more messages than CSV rows ({len(want)})")
                return 1
            expect = want[row]
            if not same(flat.pop(f"{group}.time"), expect["time"]):
                print(f"{channel.topic} message {row}: time differs")
                return 1
            for name, value in flat.items():
                if name not in expect:
                    print(f"{channel.topic} message {row}: field {name} is not a CSV column")
                    return 1
                if not same(value, expect[name]):
                    print(f"{channel.topic} message {row}: {name} = {value!r}, CSV {expect[name]!r}")
                    return 1
            if message.log_time < 10**18:
                print(f"{channel.topic}: log_time {message.log_time} is not on the wall clock")
                return 1
    counts = set(seen.values())
    if counts != {len(want)}:
        print(f"messages per channel {seen}, CSV rows {len(want)}")
        return 1
    covered = {c for c in header if c == "time" or any(c.startswith(t.lstrip("/") + ".") for t in seen)}
    if covered != set(header):
        print(f"CSV columns not in any channel: {sorted(set(header) - covered)}")
        return 1
    if scene == 0 or tf == 0:
        print(f"no 3D scene: {scene} /scene and {tf} /tf messages")
        return 1
    print(f"decoded {len(want)} rows x {len(header)} columns on {len(seen)} channels, bit for bit; "
          f"{scene} scene updates of {sorted(entity_ids)}, {tf} transforms")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
