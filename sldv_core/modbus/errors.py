"""Errors of the Modbus link (defined in :mod:`sldv_core.exceptions`, re-exported here) and the exception-code names."""

from __future__ import annotations

from ..exceptions import MeasurementError, ModbusExceptionError

__all__ = ["ModbusExceptionError", "MeasurementError", "EXCEPTION_NAMES"]

#: Modbus exception codes (protocol specification, section 7)
EXCEPTION_NAMES = {
    1: "illegal function",
    2: "illegal data address",
    3: "illegal data value",
    4: "server device failure",
    5: "acknowledge",
    6: "server device busy",
    7: "negative acknowledge",
    8: "memory parity error",
    10: "gateway path unavailable",
    11: "gateway target device failed to respond",
}
