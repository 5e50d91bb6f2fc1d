#!/usr/bin/env python3
"""A Foxglove WebSocket client built from independent parts (the `websockets` package and the
ROS 2 decoder of `mcap-ros2-support`): connects to a running launch's live view, subscribes to
every channel, and decodes what arrives with the schemas the server advertised.

Usage: live_client.py ws://HOST:PORT SECONDS. Prints one `live ...` line and exits 0, or names
what went wrong and exits 1.
"""
import json
import struct
import sys
import time

from mcap_ros2._dynamic import generate_dynamic
from websockets.sync.client import connect


def main(url, seconds):
    with connect(url, subprotocols=["foxglove.websocket.v1"], open_timeout=30) as ws:
        if ws.subprotocol != "foxglove.websocket.v1":
            print(f"subprotocol {ws.subprotocol!r}")
            return 1
        info = json.loads(ws.recv(timeout=30))
        advertise = json.loads(ws.recv(timeout=30))
        if info.get("op") != "serverInfo" or advertise.get("op") != "advertise":
            print(f"greeting: {info.get('op')}, {advertise.get('op')}")
            return 1
        channels = {c["id"]: c for c in advertise["channels"]}
        decoders = {}
        for c in channels.values():
            if c["encoding"] != "cdr" or c["schemaEncoding"] != "ros2msg":
                print(f"{c['topic']}: {c['encoding']}/{c['schemaEncoding']}")
                return 1
            decoders[c["id"]] = generate_dynamic(c["schemaName"], c["schema"])[c["schemaName"]]
        subs = [{"id": k, "channelId": cid} for k, cid in enumerate(channels)]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        by_sub = {s["id"]: s["channelId"] for s in subs}
        got, times, stamps = {}, [], []
        # The run may still be starting: up to a minute for the first message, then `seconds`.
        end = time.monotonic() + 60
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=1)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                continue
            if frame[0] != 1:
                print(f"binary opcode {frame[0]}")
                return 1
            if not got:
                end = time.monotonic() + seconds
            sub, stamp = struct.unpack_from("<IQ", frame, 1)
            cid = by_sub[sub]
            msg = decoders[cid](frame[13:])
            topic = channels[cid]["topic"]
            got[topic] = got.get(topic, 0) + 1
            if topic == "/agent0":
                times.append(msg.time)
                stamps.append(stamp)
    if "/agent0" not in got or "/scene" not in got:
        print(f"messages per topic: {got}")
        return 1
    if any(b <= a for a, b in zip(times, times[1:])) or any(s < 10**18 for s in stamps):
        print("agent0 times not increasing, or stamps not on the wall clock")
        return 1
    print(f"live {sum(got.values())} messages decoded, {dict(sorted(got.items()))}; agent0 time {times[0]:.3f}..{times[-1]:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], float(sys.argv[2])))
