"""Modbus link to the scanner/LDV controller.

The register map (:mod:`.regmap`) and the codec (:mod:`.codec`) are pure and
need no pymodbus; the client (:mod:`.client`), transport, scan runner and the
controller simulator (:mod:`.server`) import pymodbus and are loaded on first
use, so ``import sldv_core.modbus`` works without it.
"""

from __future__ import annotations

import importlib

from .codec import decode_block, decode_value, encode, encode_value, out_of_range, table_image
from .errors import MeasurementError, ModbusExceptionError
from .options import ControllerOptions, SimulatorOptions
from .regmap import Block, Register, RegisterMap, RegisterMapError, default_map_path

__all__ = [
    "Register",
    "RegisterMap",
    "Block",
    "RegisterMapError",
    "default_map_path",
    "encode_value",
    "decode_value",
    "encode",
    "decode_block",
    "table_image",
    "out_of_range",
    "ModbusExceptionError",
    "MeasurementError",
    "ControllerOptions",
    "SimulatorOptions",
    # lazily loaded (need pymodbus):
    "ScannerController",
    "Measurement",
    "Snapshot",
    "ModbusTransport",
    "run_scan",
    "ScanReport",
    "JsonLinesSink",
    "MemorySink",
    "record_targets",
    "ControllerSimulator",
    "Faults",
]

_LAZY = {
    "ScannerController": "client",
    "Measurement": "client",
    "Snapshot": "client",
    "ModbusTransport": "transport",
    "run_scan": "runner",
    "ScanReport": "runner",
    "JsonLinesSink": "runner",
    "MemorySink": "runner",
    "record_targets": "runner",
    "ControllerSimulator": "server",
    "Faults": "faults",
}


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{mod}"), name)
