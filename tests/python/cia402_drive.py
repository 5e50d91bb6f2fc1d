"""The application of one CiA 402 drive on top of the Python `canopen` package: the package is
the protocol stack (LocalNode: SDO server, NMT slave, heartbeat producer per 0x1017, EMCY
producer, PDO maps); this module adds what a drive's firmware adds. Written from CiA 301 /
CiA 402 and docs/protocols.md, importing nothing of Cohort's.

- The PDO maps are re-read from the dictionary (the package's PdoMap.read, through the local
  SDO server) after the master changed a PDO object, before they are next used (in NMT
  operational; a re-read takes ~1 ms, too long for every SYNC of the configuration), so
  whatever mapping it wrote by SDO is what the package's PDO objects pack and unpack. The CiA 301 rules a drive enforces on those
  writes are checked here (the package accepts anything).
- At SYNC: the motor model advances, buffered synchronous RPDOs are applied, the power state
  machine takes the controlword, and the synchronous TPDOs go out.
- Heartbeat consumer (0x1016:01, producer id << 16 | ms), checked against kernel arrival times
  of the frames; on a loss, abort connection option 0x6007 (1 fault, 2 disable voltage,
  3 quick stop), error register bits 0x11 and EMCY 0x8130; EMCY 0x0000 when it comes back.
- Motor: an inertia against viscous friction, torque in per mille of 0x6076 applied only in
  operation enabled, NMT operational and mode 10; quick stop brakes at the max torque 0x6072.
"""
import math

from canopen import LocalNode
from canopen.sdo import SdoAbortedError

import cia402_od

SOD, RTSO, SO, OE, QSA, FRA, FAULT = (
    "switch on disabled", "ready to switch on", "switched on", "operation enabled",
    "quick stop active", "fault reaction active", "fault",
)
STATUS = {SOD: 0x40, RTSO: 0x21, SO: 0x23, OE: 0x27, QSA: 0x07, FRA: 0x0F, FAULT: 0x08}
VOLTAGE = {RTSO, SO, OE, QSA, FRA}
NO_OBJECT, NOT_MAPPABLE, PDO_TOO_LONG = 0x0602_0000, 0x0604_0041, 0x0604_0042
OUT_OF_RANGE, WRONG_STATE = 0x0609_0030, 0x0800_0022


def command(cw):
    """CiA 402 controlword decoding, in the order the bits take precedence."""
    if not cw & 0x02:
        return "disable voltage"
    if not cw & 0x04:
        return "quick stop"
    if not cw & 0x01:
        return "shutdown"
    if not cw & 0x08:
        return "switch on"
    return "enable operation"


class Drive:
    def __init__(self, network, node_id, rated_mnm, counts_per_rev, inertia, damping):
        self.node = LocalNode(node_id, cia402_od.build(node_id, rated_mnm))
        network.add_node(self.node)
        self.network, self.id, self.cpr = network, node_id, counts_per_rev
        self.inertia, self.damping = inertia, damping
        self.power, self.prev_cw, self.nmt = SOD, 0, None
        self.theta = self.omega = self.torque_nm = 0.0
        self.last_sync = None
        self.pending = {}  # RPDO map → payload, applied at the next SYNC
        self.sync_count = {}
        self.dirty = True
        self.consumer = {"armed": False, "last": None, "lost": False, "gap_max": 0.0}
        self.counts = {k: 0 for k in ("syncs", "rpdos_received", "rpdos_applied", "rpdos_short", "tpdos_sent",
                                      "emcys_sent", "heartbeat_losses", "sdo_writes", "sdo_refused")}
        self.emcys = {}
        self.vars = {}  # (index, sub) → the dictionary's variable and its struct
        self.consumer_ever_set = False
        self.node.add_write_callback(self.on_write)
        for m in self.node.rpdo.map.values():
            m.add_callback(self.on_rpdo)
        network.subscribe(0x080, self.on_sync)
        network.subscribe(0x000, self.on_nmt)

    # -- dictionary access (the drive's own side, bypassing SDO access rights) --
    # What LocalNode.get_data / set_data do for this dictionary's numbers (stored bytes, else
    # the default; this drive has no read callbacks), without their lookups: eight drives
    # answering SYNC at 1 kHz from one Python process leave no time for them.
    def var(self, index, sub=0):
        """The entry's variable and its struct, looked up once."""
        key = (index, sub)
        e = self.vars.get(key)
        if e is None:
            v = self.node.object_dictionary.get_variable(index, sub)
            e = self.vars[key] = (v, v.STRUCT_TYPES[v.data_type])
        return e

    def raw(self, index, sub=0):
        try:
            return self.node.data_store[index][sub]
        except KeyError:
            v, st = self.var(index, sub)
            return st.pack(v.default)

    def get(self, index, sub=0):
        return self.var(index, sub)[1].unpack(self.raw(index, sub))[0]

    def put(self, index, value, sub=0):
        self.node.data_store.setdefault(index, {})[sub] = self.var(index, sub)[1].pack(value)

    def boot(self):
        """Power-up: boot-up message, then pre-operational (CiA 301)."""
        self.node.nmt.send_command(0x81)
        self.node.nmt.send_command(0x80)
        self.nmt = self.node.nmt.state
        self.power = SOD
        self.reload_pdos()
        self.publish()

    def emcy(self, code):
        self.node.emcy.send(code, self.get(0x1001))
        self.counts["emcys_sent"] += 1
        key = f"0x{code:04X}"
        self.emcys[key] = self.emcys.get(key, 0) + 1

    # -- SDO writes: the CiA 301 / CiA 402 rules the package leaves to the application --
    def on_write(self, index, subindex, od, data, **_):
        try:
            self.check_write(index, subindex, od.decode_raw(data))
        except SdoAbortedError:
            self.counts["sdo_refused"] += 1
            raise
        self.counts["sdo_writes"] += 1
        if 0x1400 <= index <= 0x1BFF:
            self.dirty = True
        if index == 0x1016:
            self.consumer.update(armed=False, last=None)
            if self.consumer["lost"]:
                self.consumer["lost"] = False
                self.put(0x1001, self.get(0x1001) & ~0x11)
            if od.decode_raw(data):
                self.consumer_ever_set = True

    def check_write(self, index, sub, value):
        if index == 0x6060:
            if value not in (0, 10):
                raise SdoAbortedError(OUT_OF_RANGE)
            self.put(0x6061, value)
        elif index == 0x6007 and not 0 <= value <= 3:
            raise SdoAbortedError(OUT_OF_RANGE)
        elif index == 0x1016 and value >> 24:
            raise SdoAbortedError(OUT_OF_RANGE)
        elif index in range(0x1400, 0x1404) or index in range(0x1800, 0x1804):
            if sub == 1:
                old = self.get(index, 1)
                if not old & cia402_od.PDO_INVALID and not value & cia402_od.PDO_INVALID \
                        and (old ^ value) & 0x1FFF_FFFF:
                    raise SdoAbortedError(OUT_OF_RANGE)  # COB-ID changed while the PDO is valid
                if value & 0x2000_0000:
                    raise SdoAbortedError(OUT_OF_RANGE)  # 29-bit COB-IDs are not supported
            if sub == 2 and 241 <= value <= 251:
                raise SdoAbortedError(OUT_OF_RANGE)
        elif index in range(0x1600, 0x1604) or index in range(0x1A00, 0x1A04):
            comm = index - 0x200
            if not self.get(comm, 1) & cia402_od.PDO_INVALID:
                raise SdoAbortedError(WRONG_STATE)  # mapping changes only while disabled
            if sub == 0:
                self.check_mapping(index, value)
            elif self.get(index, 0) != 0:
                raise SdoAbortedError(WRONG_STATE)  # entries only while the count is 0
            else:
                self.check_entry(index, value)

    def check_entry(self, index, value):
        obj = self.node.object_dictionary.get_variable(value >> 16, (value >> 8) & 0xFF)
        if obj is None:
            raise SdoAbortedError(NO_OBJECT)
        if not obj.pdo_mappable or len(obj) != value & 0xFF or (index < 0x1A00 and not obj.writable):
            raise SdoAbortedError(NOT_MAPPABLE)

    def check_mapping(self, index, count):
        if count > 8:
            raise SdoAbortedError(OUT_OF_RANGE)
        entries = [self.get(index, s) for s in range(1, count + 1)]
        for e in entries:
            self.check_entry(index, e)
        if sum(e & 0xFF for e in entries) > 64:
            raise SdoAbortedError(PDO_TOO_LONG)

    def reload_pdos(self):
        """The package's PDO maps, re-read from what the dictionary now holds."""
        for maps in (self.node.rpdo.map, self.node.tpdo.map):
            for m in maps.values():
                if m.enabled and m.cob_id is not None:
                    self.network.unsubscribe(m.cob_id, m.on_message)
                m.read()
        self.pending.clear()
        self.dirty = False

    # -- NMT --
    def on_nmt(self, can_id, data, timestamp):
        if len(data) < 2 or data[1] not in (0, self.id):
            return
        state = self.node.nmt.state  # the package has already followed the command
        if data[0] in (0x81, 0x82):
            keep = {} if data[0] == 0x81 else {i: v for i, v in self.node.data_store.items() if i >= 0x2000}
            self.node.nmt.stop_heartbeat()
            self.node.data_store.clear()
            self.node.data_store.update(keep)
            self.consumer.update(armed=False, last=None, lost=False)
            if data[0] == 0x81:
                self.power, self.theta, self.omega = SOD, 0.0, 0.0
            self.dirty = True
            self.boot()
            return
        if self.nmt == "OPERATIONAL" and state != "OPERATIONAL" and self.power == OE:
            self.power = QSA  # leaving operational while enabled stops the motor
        if state != self.nmt:
            self.pending.clear()
            if state == "OPERATIONAL" and self.dirty:
                self.reload_pdos()
        self.nmt = state
        self.publish()

    # -- heartbeat consumer --
    def consumer_entry(self):
        v = self.get(0x1016, 1)
        producer, ms = (v >> 16) & 0xFF, v & 0xFFFF
        return (producer, ms) if 1 <= producer <= 127 and ms > 0 else None

    def on_heartbeat(self, producer, t):
        e = self.consumer_entry()
        if e is None or e[0] != producer:
            return
        c = self.consumer
        if c["last"] is not None and c["armed"]:
            c["gap_max"] = max(c["gap_max"], t - c["last"])
        c.update(armed=True, last=t)
        if c["lost"]:
            c["lost"] = False
            self.put(0x1001, self.get(0x1001) & ~0x11)
            if self.power != FAULT:
                self.emcy(0x0000)

    def check_consumer(self, now):
        c = self.consumer
        if not c["armed"] or c["lost"] or self.nmt not in ("PRE-OPERATIONAL", "OPERATIONAL"):
            return
        e = self.consumer_entry()
        if e is None:
            return
        if now - c["last"] > e[1] / 1000.0:
            c["lost"] = True
            self.counts["heartbeat_losses"] += 1
            option = self.get(0x6007)
            if option == 1:
                self.power = FAULT
                self.put(0x603F, 0x8130)
            elif option == 2 or (option == 3 and self.power in (RTSO, SO)):
                self.power = SOD
            elif option == 3 and self.power == OE:
                self.power = QSA
            self.put(0x1001, self.get(0x1001) | 0x11)
            self.emcy(0x8130)
            self.publish()

    # -- PDOs and SYNC --
    def on_rpdo(self, m):
        if self.nmt != "OPERATIONAL":
            return
        self.counts["rpdos_received"] += 1
        if len(m.data) * 8 < m.length:
            self.counts["rpdos_short"] += 1
            self.emcy(0x8210)
            return
        if m.trans_type is not None and m.trans_type <= 240:
            self.pending[m] = bytes(m.data)
        else:
            self.apply(m, bytes(m.data))

    def apply(self, m, data):
        """The package unpacks the RPDO; its values go into the dictionary as SDO writes'
        bytes do, without the write callbacks (they check SDO access, not PDOs)."""
        m.data = bytearray(data)
        store = self.node.data_store
        for v in m.map:
            store.setdefault(v.index, {})[v.subindex] = bytes(v.get_data())
        self.counts["rpdos_applied"] += 1

    def on_sync(self, can_id, data, timestamp):
        if len(data) > 1 or (data and not 1 <= data[0] <= 240):
            return
        self.counts["syncs"] += 1
        if self.dirty and self.nmt == "OPERATIONAL":
            self.reload_pdos()
        dt = 0.0 if self.last_sync is None else min(max(timestamp - self.last_sync, 0.0), 0.05)
        self.last_sync = timestamp
        self.advance(dt)
        for m, payload in list(self.pending.items()):
            self.apply(m, payload)
        self.pending.clear()
        self.control(self.get(0x6040))
        self.publish()
        if self.nmt == "OPERATIONAL":
            self.transmit_tpdos()

    def transmit_tpdos(self):
        for m in self.node.tpdo.map.values():
            t = m.trans_type
            if not m.enabled or t is None or t > 240:
                continue
            n = self.sync_count.get(m, 0) + 1
            self.sync_count[m] = n
            if t > 1 and n % t:
                continue
            for v in m.map:
                v.set_data(self.raw(v.index, v.subindex))
            m.transmit()
            self.counts["tpdos_sent"] += 1

    # -- CiA 402 power state machine --
    def control(self, cw):
        edge = cw & 0x80 and not self.prev_cw & 0x80
        self.prev_cw = cw
        p = self.power
        if p == FAULT:
            if edge:
                self.power = SOD
                self.put(0x603F, 0)
                self.put(0x1001, 0)
                self.emcy(0x0000)
            return
        if p == FRA or cw & 0x80:
            return
        cmd = command(cw)
        if cmd == "enable operation" and self.consumer["lost"]:
            cmd = "switch on"  # no enabling while the master's heartbeat is missing
        if cmd == "disable voltage" or (cmd == "quick stop" and p in (RTSO, SO)):
            self.power = SOD
        elif p == OE and cmd == "quick stop":
            self.power = QSA
        elif p in (SOD, SO, OE) and cmd == "shutdown":
            self.power = RTSO
        elif p in (RTSO, OE) and cmd == "switch on":
            self.power = SO
        elif p in (RTSO, SO) and cmd == "enable operation":
            self.power = OE

    def advance(self, dt):
        """The motor over the last SYNC period, with the torque applied during it."""
        rated = self.get(0x6076) / 1000.0
        limit = self.get(0x6072) / 1000.0 * rated
        if self.power == OE and self.nmt == "OPERATIONAL" and self.get(0x6061) == 10:
            tau = max(-limit, min(limit, self.get(0x6071) / 1000.0 * rated))
        elif self.power == QSA and dt > 0:
            tau = -math.copysign(min(limit, self.inertia * abs(self.omega) / dt), self.omega)
        else:
            tau = 0.0
        self.torque_nm = tau
        self.omega += (tau - self.damping * self.omega) / self.inertia * dt
        self.theta += self.omega * dt
        if self.power == QSA and abs(self.omega) < 1e-3:
            self.omega = 0.0
            if self.get(0x605A) in (0, 1, 2, 3, 4):
                self.power = SOD

    def publish(self):
        """The drive's actual values into its dictionary, for SDO reads and TPDOs."""
        word = STATUS[self.power] | (0x10 if self.power in VOLTAGE else 0) | 0x200
        self.put(0x6041, word)
        counts = round(self.theta / (2 * math.pi) * self.cpr)
        self.put(0x6064, (counts + 2**31) % 2**32 - 2**31)
        self.put(0x606C, max(-2**31, min(2**31 - 1, round(self.omega / (2 * math.pi) * self.cpr))))
        rated = self.get(0x6076) / 1000.0
        self.put(0x6077, max(-32768, min(32767, round(self.torque_nm / rated * 1000.0))))

    def report(self):
        if self.dirty:
            self.reload_pdos()  # what the dictionary holds, as the package reads it
        e = self.consumer_entry()
        maps = {}
        for kind, pdo in (("rpdo", self.node.rpdo), ("tpdo", self.node.tpdo)):
            for k, m in pdo.map.items():
                if m.enabled:
                    maps[f"{kind}{k}"] = {
                        "cob_id": f"0x{m.cob_id:03X}", "transmission_type": m.trans_type,
                        "map": [f"0x{v.index:04X}:{v.subindex:02X}/{v.length}" for v in m.map],
                    }
        return dict(
            node=self.id, nmt=(self.nmt or "").lower(), power=self.power, statusword=f"0x{self.get(0x6041):04X}",
            mode_display=self.get(0x6061), consumer_entry=f"0x{self.get(0x1016, 1):08X}",
            consumer_ever_set=self.consumer_ever_set, consumer_cleared=e is None,
            abort_option=self.get(0x6007), heartbeat_producer_ms=self.get(0x1017),
            master_heartbeat_gap_max_ms=round(self.consumer["gap_max"] * 1000.0, 3),
            emcys=self.emcys, emcy_8130=self.emcys.get("0x8130", 0), pdos=maps,
            position_rad=self.theta, velocity_rad_s=self.omega, **self.counts,
        )
