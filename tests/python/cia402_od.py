"""The object dictionary of one CiA 402 drive in cyclic synchronous torque, built in code for
the Python `canopen` package's LocalNode (no EDS file), so the interoperability test's drives
come from an independent CANopen stack. The defaults are deliberately not the CST mapping our
master relies on (RPDO1 maps the controlword only, TPDO1 the statusword only, transmission type
255, RPDO2-4 / TPDO2-4 enabled with other maps): a master that skips a step of its SDO
configuration shows it. Types and indices: CiA 301 and CiA 402.
"""
from canopen.objectdictionary import ODRecord, ODVariable, ObjectDictionary
from canopen.objectdictionary.datatypes import (
    INTEGER8,
    INTEGER16,
    INTEGER32,
    UNSIGNED8,
    UNSIGNED16,
    UNSIGNED32,
)

PDO_INVALID = 0x8000_0000


def entry(index, sub, bits):
    return index << 16 | sub << 8 | bits


def var(name, index, sub, dtype, access, default, pdo=False):
    v = ODVariable(name, index, sub)
    v.data_type, v.access_type, v.default, v.pdo_mappable = dtype, access, default, pdo
    return v


def record(name, index, members):
    r = ODRecord(name, index)
    for m in members:
        r.add_member(m)
    return r


def pdo_objects(od, node, comm, mapping, cob_base, maps, prefix):
    """Four PDOs: communication (COB-ID, type, inhibit time, event timer) and mapping."""
    for k in range(4):
        cob = cob_base + 0x100 * k + node
        od.add_object(record(f"{prefix}{k + 1} communication", comm + k, [
            var("highest sub-index", comm + k, 0, UNSIGNED8, "const", 5),
            var("COB-ID", comm + k, 1, UNSIGNED32, "rw", cob),
            var("transmission type", comm + k, 2, UNSIGNED8, "rw", 255),
            var("inhibit time", comm + k, 3, UNSIGNED16, "rw", 0),
            var("event timer", comm + k, 5, UNSIGNED16, "rw", 0),
        ]))
        entries = maps[k]
        od.add_object(record(f"{prefix}{k + 1} mapping", mapping + k, [
            var("number of entries", mapping + k, 0, UNSIGNED8, "rw", len(entries)),
        ] + [
            var(f"entry {s}", mapping + k, s, UNSIGNED32, "rw", entries[s - 1] if s <= len(entries) else 0)
            for s in range(1, 9)
        ]))


def build(node, rated_torque_mnm):
    od = ObjectDictionary()
    od.node_id = node
    add = od.add_object
    add(var("device type", 0x1000, 0, UNSIGNED32, "ro", 0x0002_0000 | 402))
    add(var("error register", 0x1001, 0, UNSIGNED8, "ro", 0))
    add(record("consumer heartbeat time", 0x1016, [
        var("highest sub-index", 0x1016, 0, UNSIGNED8, "const", 1),
        var("consumer 1", 0x1016, 1, UNSIGNED32, "rw", 0),
    ]))
    add(var("producer heartbeat time", 0x1017, 0, UNSIGNED16, "rw", 0))
    add(record("identity", 0x1018, [
        var("highest sub-index", 0x1018, 0, UNSIGNED8, "const", 4),
        var("vendor id", 0x1018, 1, UNSIGNED32, "ro", 0),
        var("product code", 0x1018, 2, UNSIGNED32, "ro", 0x402),
        var("revision", 0x1018, 3, UNSIGNED32, "ro", 1),
        var("serial number", 0x1018, 4, UNSIGNED32, "ro", node),
    ]))
    cw, sw, mode, mode_d = entry(0x6040, 0, 16), entry(0x6041, 0, 16), entry(0x6060, 0, 8), entry(0x6061, 0, 8)
    pdo_objects(od, node, 0x1400, 0x1600, 0x200, [[cw], [cw, mode], [], []], "RPDO")
    pdo_objects(od, node, 0x1800, 0x1A00, 0x180, [[sw], [sw, mode_d], [], []], "TPDO")
    add(var("abort connection option code", 0x6007, 0, INTEGER16, "rw", 1))
    add(var("error code", 0x603F, 0, UNSIGNED16, "ro", 0))
    add(var("controlword", 0x6040, 0, UNSIGNED16, "rw", 0, pdo=True))
    add(var("statusword", 0x6041, 0, UNSIGNED16, "ro", 0, pdo=True))
    add(var("quick stop option code", 0x605A, 0, INTEGER16, "rw", 2))
    add(var("modes of operation", 0x6060, 0, INTEGER8, "rw", 0, pdo=True))
    add(var("modes of operation display", 0x6061, 0, INTEGER8, "ro", 0, pdo=True))
    add(var("position actual value", 0x6064, 0, INTEGER32, "ro", 0, pdo=True))
    add(var("velocity actual value", 0x606C, 0, INTEGER32, "ro", 0, pdo=True))
    add(var("target torque", 0x6071, 0, INTEGER16, "rw", 0, pdo=True))
    add(var("max torque", 0x6072, 0, UNSIGNED16, "rw", 3000))
    add(var("motor rated torque", 0x6076, 0, UNSIGNED32, "ro", rated_torque_mnm))
    add(var("torque actual value", 0x6077, 0, INTEGER16, "ro", 0, pdo=True))
    add(var("supported drive modes", 0x6502, 0, UNSIGNED32, "ro", 1 << 9))
    return od
