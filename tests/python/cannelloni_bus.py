"""A python-can bus that speaks cannelloni (CAN over UDP, protocol version 2, DATA packets), so
the Python `canopen` stack can sit on the other end of Cohort's cannelloni master without a CAN
interface. Written from the wire format alone (docs/protocols.md, "cannelloni"); nothing of
Cohort's is imported.

Packet: version 2, op code 0 (DATA), sequence number (+1 per packet, wraps), frame count u16
BE; per frame the SocketCAN identifier word u32 BE (bit 31 extended, 30 remote, 29 error), a
length byte (bit 7: CAN FD, then one flags byte) and the data. Frames sent from the thread that
opened a batch (`batch()`) go out together in one packet when it closes; all others at once.
Received frames carry the kernel's arrival time (SO_TIMESTAMPNS, wall clock), so a stall of
this process never makes frames look late. Packets that break the format are counted in
`malformed` and dropped whole.
"""
import select
import socket
import struct
import threading
import time
from contextlib import contextmanager

import can

SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux; Python does not export it
EFF, RTR, ERR = 0x8000_0000, 0x4000_0000, 0x2000_0000
FD_LENGTHS = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64}


def addr(text):
    host, port = text.rsplit(":", 1)
    return socket.gethostbyname(host), int(port)


def encode_frame(msg):
    word = msg.arbitration_id | (EFF if msg.is_extended_id else 0) | (RTR if msg.is_remote_frame else 0)
    data = b"" if msg.is_remote_frame else bytes(msg.data)
    if msg.is_fd:
        flags = (0x01 if msg.bitrate_switch else 0) | (0x02 if msg.error_state_indicator else 0)
        return struct.pack(">IBB", word, 0x80 | len(data), flags) + data
    length = msg.dlc if msg.is_remote_frame else len(data)
    return struct.pack(">IB", word, length) + data


def decode_packet(buf, timestamp):
    """The frames of one packet, or None when it breaks the format."""
    if len(buf) < 5 or buf[0] != 2 or buf[1] != 0:
        return None
    count = struct.unpack_from(">H", buf, 3)[0]
    pos, frames = 5, []
    for _ in range(count):
        if pos + 5 > len(buf):
            return None
        word, length = struct.unpack_from(">IB", buf, pos)
        pos += 5
        fd, flags = bool(length & 0x80), 0
        length &= 0x7F
        if fd:
            if pos + 1 > len(buf):
                return None
            flags = buf[pos] & ~0x04  # the kernel's CANFD_FDF bit is dropped
            pos += 1
            if flags & ~0x03 or length not in FD_LENGTHS or word & RTR:
                return None
        elif length > 8:
            return None
        ext, rtr, err = bool(word & EFF), bool(word & RTR), bool(word & ERR)
        ident = word & 0x1FFF_FFFF
        if (not ext and ident > 0x7FF) or (rtr and err):
            return None
        n = 0 if rtr else length
        if pos + n > len(buf):
            return None
        frames.append(
            can.Message(
                timestamp=timestamp,
                arbitration_id=ident,
                is_extended_id=ext,
                is_remote_frame=rtr,
                is_error_frame=err,
                is_fd=fd,
                bitrate_switch=bool(flags & 0x01),
                error_state_indicator=bool(flags & 0x02),
                dlc=length,
                data=bytes(buf[pos:pos + n]),
                check=False,
            )
        )
        pos += n
    return frames if pos == len(buf) else None


class CannelloniBus(can.BusABC):
    """`CannelloniBus(bind="host:port", peer="host:port")`: one UDP socket, one peer."""

    def __init__(self, channel=None, bind="127.0.0.1:20001", peer="127.0.0.1:20000", **kwargs):
        super().__init__(channel=channel or bind, **kwargs)
        self.channel_info = f"cannelloni {bind} <-> {peer}"
        self._peer = addr(peer)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        self._sock.bind(addr(bind))
        self._sock.setblocking(False)
        self._lock = threading.Lock()
        self._seq = 0
        self._queue = []
        self._batch_thread = None
        self._batch = []
        self.malformed = self.foreign = self.packets_sent = self.packets_received = 0
        self.frames_sent = self.frames_received = self.send_errors = 0

    def _send_packet(self, frames):
        with self._lock:
            head = struct.pack(">BBBH", 2, 0, self._seq, len(frames))
            self._seq = (self._seq + 1) & 0xFF
            try:
                self._sock.sendto(head + b"".join(frames), self._peer)
                self.packets_sent += 1
                self.frames_sent += len(frames)
            except OSError:
                self.send_errors += 1

    def send(self, msg, timeout=None):
        frame = encode_frame(msg)
        if self._batch_thread == threading.get_ident():
            self._batch.append(frame)
            if len(self._batch) >= 64:
                self._send_packet(self._batch)
                self._batch = []
        else:
            self._send_packet([frame])

    @contextmanager
    def batch(self):
        """Frames this thread sends inside the block leave as one packet at its end."""
        self._batch_thread = threading.get_ident()
        try:
            yield
        finally:
            self._batch_thread = None
            if self._batch:
                self._send_packet(self._batch)
                self._batch = []

    def _recv_internal(self, timeout):
        if not self._queue:
            self._read(timeout)
        return (self._queue.pop(0), False) if self._queue else (None, False)

    def _read(self, timeout):
        if timeout is None or timeout > 0:
            if not select.select([self._sock], [], [], timeout)[0]:
                return
        while True:
            try:
                buf, anc, _flags, src = self._sock.recvmsg(2048, socket.CMSG_SPACE(16))
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                continue  # an ICMP error left over from a send
            if src != self._peer:
                self.foreign += 1
                continue
            stamp = time.time()
            for level, kind, data in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
                    sec, nsec = struct.unpack_from("qq", data)
                    stamp = sec + nsec * 1e-9
            frames = decode_packet(buf, stamp)
            self.packets_received += 1
            if frames is None:
                self.malformed += 1
                continue
            self.frames_received += len(frames)
            self._queue.extend(frames)
            return

    def fileno(self):
        return self._sock.fileno()

    def shutdown(self):
        super().shutdown()
        self._sock.close()
