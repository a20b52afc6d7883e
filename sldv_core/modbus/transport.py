"""Request layer over pymodbus: timeouts, bounded retries with backoff, automatic reconnect.

Every failure ends in an error of :mod:`sldv_core.exceptions` that says what
failed: :class:`~sldv_core.exceptions.ControllerConnectionError` (cannot
connect / link dropped and could not be re-established),
:class:`~sldv_core.exceptions.ControllerTimeout` (no reply in time) or
:class:`~sldv_core.modbus.errors.ModbusExceptionError` (the device answered
with an exception code).
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterable

from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.framer import FramerType

from ..exceptions import ControllerConnectionError, ControllerTimeout, InputError
from .errors import EXCEPTION_NAMES, ModbusExceptionError
from .options import ControllerOptions

__all__ = ["ModbusTransport"]

# pymodbus logs every failed request at ERROR level; this layer reports them as exceptions instead.
logging.getLogger("pymodbus").setLevel(logging.CRITICAL)

_READ = {
    "holding": "read_holding_registers",
    "input": "read_input_registers",
    "coil": "read_coils",
    "discrete": "read_discrete_inputs",
}
_FC = {"holding": 3, "input": 4, "coil": 1, "discrete": 2}
_TABLE_TEXT = {
    "holding": "holding registers",
    "input": "input registers",
    "coil": "coils",
    "discrete": "discrete inputs",
}
# exception codes worth retrying: the device says it is busy, not that the request is wrong
_TRANSIENT_CODES = {5, 6}


class ModbusTransport:
    """A Modbus TCP (or RTU serial) connection with retries and reconnect.

    Parameters
    ----------
    host : str
        Host name or IP (TCP), ignored with ``serial_port``.
    port : int
        TCP port.
    device_id : int
        Modbus unit/device id.
    serial_port : str, optional
        Use Modbus RTU on this serial device (e.g. ``"/dev/ttyUSB0"``, or a
        pyserial URL) instead of TCP; ``host`` and ``port`` are then ignored.
        8 data bits, no parity, 1 stop bit, ``options.baudrate`` bits/s. Needs
        pyserial. Timeouts, retries (each after closing and re-opening the
        device) and errors are the same as over TCP.
    options : ControllerOptions, optional
        The link fields apply: ``timeout_s`` (connect and per-request reply
        timeout), ``retries`` (further attempts after a failed request, each
        after closing and re-opening the connection, so a late reply cannot be
        taken for the next one), ``backoff_s`` (delay before the first retry,
        doubled on each further one, capped at ``max_backoff_s``) and
        ``baudrate``. Default ``ControllerOptions()``.

    Examples
    --------
    >>> from sldv_core.modbus import ControllerOptions
    >>> t = ModbusTransport("127.0.0.1", 1, options=ControllerOptions(timeout_s=0.2, retries=0))
    >>> try:
    ...     t.read("input", 0, 2)
    ... except Exception as exc:
    ...     print(type(exc).__name__)
    ControllerConnectionError
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int = 502,
        *,
        device_id: int = 1,
        serial_port: str | None = None,
        options: ControllerOptions | None = None,
    ):
        opt = ControllerOptions() if options is None else options
        if not isinstance(opt, ControllerOptions):
            raise InputError(f"options must be a ControllerOptions; got {type(opt).__name__}")
        self.host, self.port, self.device_id = host, int(port), int(device_id)
        self.timeout_s, self.retries = opt.timeout_s, opt.retries
        self.backoff_s, self.max_backoff_s = opt.backoff_s, opt.max_backoff_s
        self.serial_port, self.baudrate = (str(serial_port) if serial_port else None), None
        if serial_port:
            self.baudrate = baudrate = opt.baudrate
            try:
                # retries=0: this layer retries itself, after re-opening the device
                self._client = ModbusSerialClient(
                    self.serial_port, framer=FramerType.RTU, baudrate=baudrate, timeout=self.timeout_s, retries=0
                )
            except RuntimeError as exc:  # pymodbus: pyserial missing
                raise ControllerConnectionError(
                    f"Modbus RTU on {serial_port} needs pyserial (pip install pyserial): {exc}"
                ) from None
            self.where = f"{self.serial_port} (RTU, {baudrate} baud)"
        else:
            self._client = ModbusTcpClient(host, port=self.port, timeout=self.timeout_s, retries=0)
            self.where = f"{host}:{self.port}"
        #: counters for diagnostics: requests sent, retries, reconnects
        self.stats = {"requests": 0, "retries": 0, "reconnects": 0}
        self._was_connected = False

    # -- connection -------------------------------------------------------
    def connect(self) -> None:
        """Open the connection (raises ControllerConnectionError naming the address)."""
        if self._client.connect():
            self._was_connected = True
            return
        self._client.close()
        why = ""
        if self.serial_port and "://" not in self.serial_port:
            # pymodbus swallows pyserial's reason; the common ones are cheap to tell apart
            if not os.path.exists(self.serial_port):
                why = ": no such device"
            elif not os.access(self.serial_port, os.R_OK | os.W_OK):
                why = ": permission denied (is the user in the dialout group?)"
            else:
                why = ": cannot open it (in use by another program, or not a serial device?)"
        raise ControllerConnectionError(
            f"cannot connect to the controller at {self.where} (timeout {self.timeout_s:g} s){why}"
        )

    def close(self) -> None:
        """Close the connection (the next request opens it again)."""
        self._client.close()

    @property
    def connected(self) -> bool:
        """Whether the connection is open."""
        return bool(self._client.connected)

    def __enter__(self) -> ModbusTransport:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- requests ---------------------------------------------------------
    def read(self, table: str, address: int, count: int) -> list[int] | list[bool]:
        """Read ``count`` registers (ints) or bits (bools) from ``table`` at ``address``.

        Parameters
        ----------
        table : {"holding", "input", "coil", "discrete"}
            The Modbus table.
        address : int
            First address, 0-based.
        count : int
            Registers or bits to read.

        Returns
        -------
        list of int or list of bool
            ``count`` registers (0..65535) or bits.

        Raises
        ------
        ControllerConnectionError, ControllerTimeout, ModbusExceptionError
            After the retries; the message names the address and the request.
        """
        if table not in _READ:
            raise InputError(f"unknown Modbus table {table!r}")
        what = f"read {_TABLE_TEXT[table]} {address}..{address + count - 1}"

        def do():
            rr = getattr(self._client, _READ[table])(address, count=count, device_id=self.device_id)
            self._check(rr, table, address, count, what)
            vals = rr.bits if table in ("coil", "discrete") else rr.registers
            if len(vals) < count:
                raise ModbusIOException(f"short reply: {len(vals)} of {count} values")
            return list(vals[:count])

        return self._with_retries(do, what)

    def write(self, table: str, address: int, values: Iterable[int] | Iterable[bool]) -> None:
        """Write registers (holding) or bits (coil) starting at ``address``.

        Parameters
        ----------
        table : {"holding", "coil"}
            The writable Modbus tables.
        address : int
            First address, 0-based.
        values : iterable of int, or of bool
            Registers (0..65535) or bits.

        Raises
        ------
        InputError
            A read-only table.
        ControllerConnectionError, ControllerTimeout, ModbusExceptionError
            After the retries; the message names the address and the request.
        """
        values = list(values)
        if table == "holding":
            what = f"write holding registers {address}..{address + len(values) - 1}"

            def do():
                rr = self._client.write_registers(address, values, device_id=self.device_id)
                self._check(rr, table, address, len(values), what)
        elif table == "coil":
            what = f"write coils {address}..{address + len(values) - 1}"

            def do():
                rr = self._client.write_coils(address, [bool(v) for v in values], device_id=self.device_id)
                self._check(rr, table, address, len(values), what)
        else:
            raise InputError(
                f"the {table!r} table is read-only in Modbus; only holding registers and coils can be written"
            )
        self._with_retries(do, what)

    # -- internals --------------------------------------------------------
    def _check(self, rr, table, address, count, what) -> None:
        if rr.isError():
            code = int(getattr(rr, "exception_code", 0) or 0)
            name = EXCEPTION_NAMES.get(code, "unknown exception")
            raise ModbusExceptionError(
                f"controller at {self.where} refused to {what}: Modbus exception code {code} ({name}) "
                f"at address {address}",
                code=code,
                function_code=_FC.get(table, 0),
                table=table,
                address=address,
                count=count,
            )

    def _with_retries(self, do, what):
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats["retries"] += 1
                time.sleep(min(self.backoff_s * 2 ** (attempt - 1), self.max_backoff_s))
            try:
                if not self._client.connected:
                    if self._was_connected:
                        self.stats["reconnects"] += 1
                    self.connect()
                self.stats["requests"] += 1
                return do()
            except ModbusExceptionError as exc:
                if exc.code not in _TRANSIENT_CODES:
                    raise
                last = exc
            except ControllerConnectionError as exc:
                last = exc
            except (ConnectionException, ModbusIOException, OSError, ModbusException) as exc:
                # drop the socket: a late reply to this request must not be read as the next one's
                self._client.close()
                last = exc
        n = self.retries + 1
        tries = f"{n} attempt{'s' if n > 1 else ''}"
        if isinstance(last, ModbusExceptionError):
            raise ModbusExceptionError(
                f"{last} (after {tries})",
                code=last.code,
                function_code=last.function_code,
                table=last.table,
                address=last.address,
                count=last.count,
            )
        if isinstance(last, ControllerConnectionError):
            raise ControllerConnectionError(f"{last}; could not {what} (after {tries})")
        if isinstance(last, ModbusIOException) and "No response" in str(last):
            raise ControllerTimeout(
                f"no reply from the controller at {self.where} to {what} within {self.timeout_s:g} s (after {tries})"
            )
        raise ControllerConnectionError(
            f"link to the controller at {self.where} failed to {what} (after {tries}): {last}"
        )
