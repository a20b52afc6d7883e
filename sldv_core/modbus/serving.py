"""The pymodbus layer of the controller simulator: its server classes and per-connection handler.

One layer a module, as in pymodbus: :mod:`sldv_core.modbus.server` holds the device (registers,
timing, faults) and serves it through these. ``server`` is the simulator the handler asks
(``server.sim``): its device id, faults, address map and counters.
"""

from __future__ import annotations

from pymodbus.constants import ExcCodes
from pymodbus.pdu import ExceptionResponse
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.server.requesthandler import ServerRequestHandler

from .protocol import RefusedRequest, RequestDecoder, request_spans

__all__ = ["RequestHandler", "TcpServer", "SerialServer"]


# Why a subclass of pymodbus's request handler, which pymodbus does not document as public
# (``pymodbus.server.requesthandler``), and so why setup.cfg allows only pymodbus 3.13.0 to 3.16.1,
# the range ./dev/test tries at both ends:
# - The connection-drop fault closes one connection, after its own n-th request, without a reply.
#   The public hooks of pymodbus's servers (trace_packet, trace_pdu, trace_connect) get the bytes or
#   the PDU but not the connection, and are shared by every connection of a server.
# - The replies the raw-byte tests demand (tests/modbus/test_conformance.py and the RTU tests) need
#   a decoder that answers an unknown function with exception 1 and a bad quantity with 3 (pymodbus
#   answers both with function code 0x80 and exception 1), and RTU frames of unknown functions sized;
#   the server takes no decoder, and its public custom-PDU classes replace one function code each.
# - pymodbus changes these parts even in patch releases: 3.16.3 passes the PDU to handle_request,
#   renames DecodePDU.lookupPduClass to _lookupPduClass and the custom-PDU methods encode/decode
#   to x_encode/x_decode (so even a public custom PDU written for 3.16.1 is not called), and
#   3.12 allows SimDevice's action hook only with shared blocks. A wider range would need a shim per
#   version of private code; the tests decide where this one works.
class RequestHandler(ServerRequestHandler):
    """pymodbus's per-connection handler, plus unit-id and address checks and the connection-drop fault."""

    def __init__(self, owner, *args):
        super().__init__(owner, *args)
        self._served = 0

    def _reply(self, code) -> None:
        pdu = self.last_pdu
        response = ExceptionResponse(pdu.function_code, code, device_id=pdu.dev_id, transaction=pdu.transaction_id)
        self.server_send(response, self.last_addr)

    async def handle_request(self):
        pdu = self.last_pdu
        if not pdu:
            return
        sim = self.server.sim
        if pdu.dev_id != sim.device_id:
            # a unit id this device does not serve: on TCP the reply a gateway gives for a
            # target that does not answer (0x0B); on a serial line silence, as an RTU
            # slave not addressed must stay (pymodbus would answer exception 4)
            sim.not_served += 1
            if not self.server.serial:
                self._reply(ExcCodes.GATEWAY_NO_RESPONSE)
            return
        faults = sim.faults
        if not self.server.serial and faults.drop_after is not None:
            self._served += 1
            if self._served > faults.drop_after:
                sim.dropped += 1
                self.close()
                return
        if not isinstance(pdu, RefusedRequest) and not all(sim.mapped(*span) for span in request_spans(pdu)):
            self._reply(ExcCodes.ILLEGAL_ADDRESS)
            return
        await super().handle_request()


class TcpServer(ModbusTcpServer):
    """pymodbus's TCP server with the simulator attached: its decoder and its handler per connection."""

    serial = False

    def __init__(self, sim, context, **kwargs):
        self.sim = sim
        super().__init__(context, **kwargs)
        self.decoder = RequestDecoder(True)

    def callback_new_connection(self):
        return RequestHandler(self, self.trace_packet, self.trace_pdu, self.trace_connect)


class SerialServer(ModbusSerialServer):
    """pymodbus's serial server (one "connection": the open device) with the simulator attached."""

    serial = True

    def __init__(self, sim, context, **kwargs):
        self.sim = sim
        super().__init__(context, **kwargs)
        self.decoder = RequestDecoder(True)

    def callback_new_connection(self):
        return RequestHandler(self, self.trace_packet, self.trace_pdu, self.trace_connect)
