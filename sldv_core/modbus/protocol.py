"""Modbus protocol rules the controller simulator applies on top of pymodbus (3.13.0 to 3.16.1).

pymodbus answers a request it cannot decode (an unknown function code, a
quantity of 0 or over the limit) with function code 0x80 and exception 1,
whatever the request was; it treats every bit in the 16-bit word of a mapped
bit as mapped; and over RTU it skips a frame of a function it cannot size. The
pieces here give the replies of the Modbus Application Protocol Specification
v1.1b3, section 7: :class:`RequestDecoder` (exception 1 for an unknown function,
3 for a bad quantity or byte count), :func:`request_spans` (the addresses a
request touches, for the exception-2 check against the register map) and
:func:`bind_problem` (why a TCP port cannot be bound). See docs/modbus.md,
"How the simulator answers".

Examples
--------
>>> quantity_ok(bytes([3, 0, 0, 0, 125])), quantity_ok(bytes([3, 0, 0, 0, 126]))
(True, False)
"""

from __future__ import annotations

import errno
import socket
import struct

from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU, ExceptionResponse, ModbusPDU

__all__ = [
    "FUNCTION_TABLES",
    "EXCEPTION_CODES",
    "quantity_ok",
    "RefusedRequest",
    "UnknownRtuFrame",
    "RequestDecoder",
    "request_spans",
    "bind_problem",
]

#: The function codes served, and the table each one addresses; any other code is "illegal function".
FUNCTION_TABLES = {
    1: "coil",
    5: "coil",
    15: "coil",
    2: "discrete",
    3: "holding",
    6: "holding",
    16: "holding",
    22: "holding",
    23: "holding",
    4: "input",
}

#: The exception codes the Modbus specification defines (what the ``exception_code`` fault may inject).
EXCEPTION_CODES = tuple(int(c) for c in ExcCodes)


def quantity_ok(frame: bytes) -> bool:
    """Quantity, byte count and length of a request PDU, as the Modbus application protocol v1.1b3 bounds them.

    ``frame`` is the PDU: function code, then data. A request that fails here is
    answered with exception 3 (illegal data value), before its address is looked at.
    """
    fc, data = frame[0], frame[1:]

    def u16(k):
        return struct.unpack(">H", data[k : k + 2])[0]

    if fc in (1, 2, 3, 4):
        return len(data) == 4 and 1 <= u16(2) <= (2000 if fc in (1, 2) else 125)
    if fc == 5:
        return len(data) == 4 and u16(2) in (0x0000, 0xFF00)
    if fc == 6:
        return len(data) == 4
    if fc == 22:
        return len(data) == 6
    if fc in (15, 16):
        if len(data) < 5:
            return False
        n, nbytes = u16(2), data[4]
        want = (n + 7) // 8 if fc == 15 else 2 * n
        return 1 <= n <= (0x7B0 if fc == 15 else 0x7B) and nbytes == want and len(data) == 5 + nbytes
    if fc == 23:
        if len(data) < 9:
            return False
        nr, nw, nbytes = u16(2), u16(6), data[8]
        return 1 <= nr <= 0x7D and 1 <= nw <= 0x79 and nbytes == 2 * nw and len(data) == 9 + nbytes
    return False


class RefusedRequest(ModbusPDU):
    """A request refused before it reaches the datastore; answered with exception ``code``."""

    def __init__(self, function_code: int, code: int):
        super().__init__()
        self.function_code = function_code & 0x7F
        self.refused_code = int(code)

    async def datastore_update(self, context, device_id):
        return ExceptionResponse(self.function_code, self.refused_code)


class UnknownRtuFrame(ModbusPDU):
    """An RTU frame of a function pymodbus does not know: the rest of the buffer, when its CRC checks out."""

    @classmethod
    def calculateRtuFrameSize(cls, data: bytes) -> int:
        return len(data)


class RequestDecoder(DecodePDU):
    """pymodbus's request decoder, with the replies the specification asks for on bad requests.

    pymodbus (3.13.0 to 3.16.1) answers a request it cannot decode (an unknown function code,
    or a quantity of 0 or above the limit, which its decoders reject) with
    function code 0x80 and exception 1, whatever the request was. Here an unknown
    function gets ``fc | 0x80`` with 1 and a bad quantity ``fc | 0x80`` with 3.
    """

    def lookupPduClass(self, data: bytes):
        # The RTU framer sizes a frame by its function code, and skips a byte it cannot size;
        # so a request of an unknown function would get no reply at all. A buffer that starts
        # there and ends in a valid CRC is taken as that one frame (RTU frames are delimited
        # by silence on the line), to be answered with exception 1.
        found = super().lookupPduClass(data)
        if (
            found is None
            and len(data) >= 4
            and not data[1] & 0x80
            and FramerRTU.check_CRC(bytes(data[:-2]), (data[-2] << 8) | data[-1])
        ):
            return UnknownRtuFrame
        return found

    def decode(self, frame: bytes):
        if not frame:
            return None
        fc = int(frame[0])
        if fc not in FUNCTION_TABLES:
            return RefusedRequest(fc, ExcCodes.ILLEGAL_FUNCTION)
        if not quantity_ok(bytes(frame)):
            return RefusedRequest(fc, ExcCodes.ILLEGAL_VALUE)
        pdu = super().decode(frame)
        return pdu if pdu is not None else RefusedRequest(fc, ExcCodes.ILLEGAL_VALUE)


def request_spans(pdu) -> list:
    """(table, first address, count) of every range a decoded request touches."""
    fc = pdu.function_code
    table = FUNCTION_TABLES[fc]
    if fc == 23:
        return [(table, pdu.write_address, pdu.write_count), (table, pdu.read_address, pdu.read_count)]
    if fc in (5, 6, 22):
        return [(table, pdu.address, 1)]
    if fc == 15:
        return [(table, pdu.address, len(pdu.bits))]
    if fc == 16:
        return [(table, pdu.address, len(pdu.registers))]
    return [(table, pdu.address, pdu.count)]


def bind_problem(server) -> str | None:
    """Why a TCP address cannot be bound (pymodbus only says "Could not start listen"), or None."""
    if getattr(server, "serial", True):
        return None
    host, port = server.comm_params.source_address
    try:
        family = socket.AF_INET6 if ":" in str(host) else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as asyncio's create_server does
            s.bind((host, int(port)))
    except socket.gaierror:
        return f"unknown host {host!r}"
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            return f"port {port} is already in use (another server listens there; pick another --port, or 0)"
        if exc.errno == errno.EACCES:
            return f"permission denied for port {port} (ports below 1024 need privileges)"
        if exc.errno == errno.EADDRNOTAVAIL:
            return f"{host} is not an address of this machine"
        return exc.strerror or str(exc)
    return None
