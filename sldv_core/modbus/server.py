"""Controller simulator: a Modbus TCP (or RTU serial) server that plays the scanner/LDV controller.

Built on pymodbus's simulator datastore (:class:`pymodbus.simulator.SimDevice`
with one :class:`~pymodbus.simulator.SimData` per mapped quantity, in separate
coil / discrete / holding / input blocks). The dynamic behaviour comes from the device's
``action`` hook, which pymodbus awaits on every access before it reads or
writes the registers: a write of the mirror commands starts a move, a read
fills the registers from the rig state at that instant (feedback, status bits,
the latest demodulated measurement). Dropping a connection needs the
connection itself, so that one fault lives in a small subclass of pymodbus's
request handler.

The same device serves Modbus RTU on a serial line (:meth:`ControllerSimulator.serve_serial`,
pymodbus's :class:`~pymodbus.server.ModbusSerialServer` with the RTU framer):
same register map, same rig, same faults except the connection drop (a serial
line has no connection to drop; a lost reply is ``delay_s`` beyond the
client's timeout).

Conformance (docs/modbus.md, "How the simulator answers"): a request decoder and
the handler check, in the specification's order, the function code (exception
1), the quantity and byte count (3) and every address against the map, bit by
bit for coils and discrete inputs (2), before pymodbus's datastore; a mirror
command that is NaN, infinite or outside the limits is refused with 3 and not
stored; a unit id other than the device's gets 0x0B on TCP and silence on RTU.

Rig protocol (what the simulator needs of ``rig``): ``heads`` (list of Pose),
``frequency_hz``, and either ``scanner``, ``beam_hit(head, inputs)``,
``velocity(points)`` and ``ldv_sigma_mm_s`` (then ``e . v`` is computed once per
command and each measurement adds fresh complex noise of ``ldv_sigma_mm_s`` per
part, like the rig's own ``measure_los``) or just ``measure_los(head, inputs,
*, rng) -> complex (n,)`` (NaN where the beam misses), called per measurement.
:class:`sldv_core.sim.SimulatedRig` and the internal :class:`~sldv_core.modbus._minirig.MiniRig` both fit.

Timing model: after a command the mirrors move linearly to it in
``settle_time_s`` and then report settled; the demodulator restarts on every
command and completes one measurement every ``measure_period_s`` after
settling (each bumps the sequence counter), so a counter that advanced after
the settled bit was seen belongs to a measurement taken entirely at the new
point. With ``measure_period_s = 0`` every read of the input table after
settling yields a fresh measurement.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike
from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerType
from pymodbus.simulator import DataType, SimData, SimDevice

from ..exceptions import ControllerError, InputError
from ..sim import SimulatedRig
from ._operator import Operator
from .codec import decode_value, encode_value
from .faults import Faults
from .options import SimulatorOptions
from .protocol import EXCEPTION_CODES, FUNCTION_TABLES, bind_problem
from .regmap import RegisterMap
from .serving import SerialServer, TcpServer

__all__ = ["ControllerSimulator", "SimulatorOptions", "Faults", "EXCEPTION_CODES"]

# pymodbus logs each dropped connection and refused request at ERROR level; those are our faults.
logging.getLogger("pymodbus").setLevel(logging.CRITICAL)


class ControllerSimulator:
    """A simulated scanner/LDV controller on top of a simulated rig.

    Parameters
    ----------
    rig : object, optional
        The rig (see the module docstring); default: :class:`sldv_core.sim.SimulatedRig` ``.default()``.
    head : int
        Which head placement of the rig the controller drives.
    register_map : RegisterMap, optional
        Default: :meth:`RegisterMap.default`.
    device_id : int, optional
        The Modbus unit id served, 0..255 (default: the map's).
    faults : Faults, optional
        Faults to inject (none by default); may be changed while it runs.
    options : SimulatorOptions, optional
        Settle time, measurement period, reported LDV range and signal level,
        first counter value and noise seed (default ``SimulatorOptions()``).

    Examples
    --------
    >>> from sldv_core.modbus._minirig import MiniRig
    >>> sim = ControllerSimulator(MiniRig(), options=SimulatorOptions(settle_time_s=0.0))
    >>> port = sim.start()            # loopback, ephemeral port
    >>> port > 0
    True
    >>> sim.stop()
    """

    def __init__(
        self,
        rig: object | None = None,
        *,
        head: int = 0,
        register_map: RegisterMap | None = None,
        device_id: int | None = None,
        faults: Faults | None = None,
        options: SimulatorOptions | None = None,
    ):
        opt = SimulatorOptions() if options is None else options
        if not isinstance(opt, SimulatorOptions):
            raise InputError(f"options must be a SimulatorOptions; got {type(opt).__name__}")
        self.options = opt
        if rig is None:
            rig = SimulatedRig.default()
        self.rig = rig
        if not 0 <= int(head) < len(rig.heads):
            raise InputError(f"head must be 0..{len(rig.heads) - 1}; got {head}")
        self.head = int(head)
        self.map = register_map or RegisterMap.default()
        self.settle_time_s = opt.settle_time_s
        self.measure_period_s = opt.measure_period_s
        self.ldv_range = opt.ldv_range
        self.signal_level = opt.signal_level
        initial_counter, seed = opt.initial_counter, opt.seed
        self.faults = faults or Faults()
        self.faults.check()
        self.device_id = self.map.device_id if device_id is None else int(device_id)
        if not 0 <= self.device_id <= 255:
            raise InputError(f"device_id must be 0..255; got {device_id}")
        self.rng = np.random.default_rng(seed)
        self.requests = 0  # requests that reached the datastore
        self.dropped = 0  # connections dropped by the fault
        self.not_served = 0  # requests to another unit id
        self.refused_commands = 0  # mirror commands refused (NaN, infinite, out of limits)
        self._addresses = {
            t: frozenset(a for r in self.map.in_table(t) for a in range(r.address, r.end))
            for t in ("coil", "discrete", "holding", "input")
        }
        self._command_limits = self._limits()
        self.measurements = 0
        self._cmd = np.zeros(2)
        self._from = np.zeros(2)
        self._t_cmd = time.monotonic() - self.settle_time_s  # powered up at (0, 0), settled
        self._seq = int(initial_counter) & 0xFFFFFFFF
        self._n_done = 0
        self._meas = {
            "velocity_amplitude": 0.0,
            "velocity_phase": 0.0,
            "signal_level": 0.0,
            "signal_ok": False,
            "over_range": False,
        }
        # rigs with scanner/heads/beam_hit/velocity/ldv_sigma_mm_s get e . v computed once per command (fast);
        # others are asked measure_los() for every measurement
        self._exact = all(hasattr(rig, a) for a in ("scanner", "beam_hit", "velocity", "ldv_sigma_mm_s"))
        self._los_cache = None
        self.operator = None  # the simulated operator at the joystick (operate())
        self._feedback = self.map["mirror_x_feedback"].address
        self._thread = None
        self._loop = None
        self._stop = None
        self._server = None
        self.host, self.port = None, None
        self.serial_port, self.baudrate = None, None

    def mapped(self, table: str, address: int, count: int) -> bool:
        """Whether every address ``address .. address + count - 1`` of ``table`` belongs to a mapped quantity.

        Bits count one address each, registers one per 16-bit word; a request that
        touches any other address is answered with exception 2 (illegal data address).

        Parameters
        ----------
        table : {"holding", "input", "coil", "discrete"}
            The Modbus table.
        address : int
            First address, 0-based.
        count : int
            Registers or bits from ``address``.

        Returns
        -------
        bool
            False also for a count below 1.
        """
        have = self._addresses[table]
        return count >= 1 and all(a in have for a in range(address, address + count))

    def _limits(self) -> np.ndarray:
        """(2, 2) allowed [min, max] of the X and Y commands: the map's range, within the rig scanner's limits."""
        lim = np.array([[-np.inf, np.inf], [-np.inf, np.inf]])
        scanner = getattr(self.rig, "scanner", None)
        if scanner is not None:
            lim = np.array(scanner.input_limits, dtype=float)
        for k, name in enumerate(("mirror_x_command", "mirror_y_command")):
            r = self.map[name]
            lim[k] = max(lim[k, 0], r.min), min(lim[k, 1], r.max)
        return lim

    def operate(self, inputs: ArrayLike, *, samples: int = 5, hold_s: float = 0.1) -> None:
        """Put a simulated operator at the joystick, who holds the beam on each target in turn.

        For ``sldv register-targets --interval S`` against the simulator: the beam goes to
        ``inputs[0]`` at once, and ``hold_s`` after the ``samples``-th settled read of the mirror
        feedback it moves to the next one. A client's mirror command ends it.

        Parameters
        ----------
        inputs : array_like, shape (n, 2)
            The inputs the operator aims at, V, in the order of the targets file.
        samples : int
            Settled feedback reads per target (``register-targets --samples``, default 5).
        hold_s : float
            Pause before moving on, s (shorter than ``register-targets --interval``).

        Examples
        --------
        >>> from sldv_core.modbus._minirig import MiniRig
        >>> sim = ControllerSimulator(MiniRig(), options=SimulatorOptions(settle_time_s=0.0))
        >>> sim.operate([[1.0, 2.0], [-1.0, 0.5]], samples=1, hold_s=0.0)
        >>> [float(sim.values()["mirror_x_feedback"]) for _ in range(3)]
        [1.0, 1.0, 1.0]
        """
        self.operator = Operator(inputs, samples=samples, hold_s=hold_s)
        self._move(self.operator.inputs[0], time.monotonic())

    def _move(self, cmd, at) -> None:
        """Start a move of the mirrors to ``cmd`` at time ``at`` (the same model as a written command)."""
        cmd = np.asarray(cmd, dtype=float)
        if not np.array_equal(cmd, self._cmd):
            self._from = self._position(at)[0]
            self._cmd, self._t_cmd, self._n_done = cmd.copy(), at, 0

    def _operate(self, now) -> None:
        """The operator's move to the next target, dated back to when it was due."""
        at = self.operator.due(now)
        if at is not None:
            self._move(self.operator.advance(), at)

    # -- datastore ---------------------------------------------------------
    def device(self) -> SimDevice:
        """Build the pymodbus datastore of the simulator.

        Returns
        -------
        pymodbus.simulator.SimDevice
            Four separate blocks (coil, discrete, holding, input), one SimData per quantity,
            with this simulator's ``action`` hook.
        """
        blocks = []
        for table in ("coil", "discrete", "holding", "input"):
            regs = self.map.in_table(table)
            if not regs and table in ("coil", "discrete"):
                # pymodbus wants a non-empty BITS block; one unused bit at 0
                blocks.append([SimData(0, values=False, datatype=DataType.BITS)])
            elif not regs:
                blocks.append([SimData(0, datatype=DataType.INVALID)])
            elif table in ("coil", "discrete"):
                blocks.append([SimData(r.address, values=False, datatype=DataType.BITS) for r in regs])
            else:
                blocks.append([SimData(r.address, count=r.width, values=0, datatype=DataType.REGISTERS) for r in regs])
        return SimDevice(self.device_id, simdata=tuple(blocks), action=self._action)

    async def _action(self, function_code, start_address, address, count, registers, set_values):
        self.requests += 1
        f = self.faults
        table = FUNCTION_TABLES.get(function_code, "holding")
        if f.delay_s > 0 and self.requests % max(1, f.delay_every) == 0:
            await asyncio.sleep(f.delay_s)
        if f.exception_code and (f.exception_table in (None, table)) and self.requests % max(1, f.exception_every) == 0:
            return ExcCodes(int(f.exception_code))
        now = time.monotonic()
        if self.operator is not None:
            self._operate(now)
        if set_values is not None:
            if table == "holding":
                new = list(registers)
                new[address - start_address : address - start_address + len(set_values)] = set_values
                if not self._written(new, start_address, now):
                    # returned before pymodbus stores the words: the registers keep the old command
                    self.refused_commands += 1
                    return ExcCodes.ILLEGAL_VALUE
            return None
        # a status bit may be mapped to a coil too; pymodbus reads back after a coil write (5, 15),
        # and that read must not be filled, since the reply echoes the request
        if table in ("input", "discrete") or function_code == 1:
            self._fill(table, start_address, registers, now)
        if self.operator is not None and table == "input" and address <= self._feedback < address + count:
            if self._position(now)[1]:
                self.operator.counted(now)
        return None

    def _written(self, words, start, now) -> bool:
        """Take the commands in the holding words after a write; False (nothing taken) if one is not valid."""
        cmd = []
        for name in ("mirror_x_command", "mirror_y_command"):
            r = self.map[name]
            cmd.append(float(decode_value(r, words[r.address - start : r.end - start])))
        cmd = np.array(cmd)
        lim = self._command_limits
        if not (np.all(np.isfinite(cmd)) and np.all(cmd >= lim[:, 0]) and np.all(cmd <= lim[:, 1])):
            return False
        self.operator = None  # a client aims now (a scan): the operator lets go of the joystick
        if not np.array_equal(cmd, self._cmd):
            self._from = self._position(now)[0]
            self._cmd, self._t_cmd, self._n_done = cmd, now, 0
        return True

    def _position(self, now):
        if self.settle_time_s <= 0 or now >= self._t_cmd + self.settle_time_s:
            return self._cmd.copy(), True
        frac = (now - self._t_cmd) / self.settle_time_s
        return self._from + (self._cmd - self._from) * frac, False

    def _clean_los(self) -> complex:
        """Noise-free ``e . v`` at the current command, cached per command (one ray cast per point)."""
        key = (self._cmd[0], self._cmd[1])
        if self._los_cache is None or self._los_cache[0] != key:
            rig, x = self.rig, self._cmd[None, :]
            pts, hit = rig.beam_hit(self.head, x)
            pose = rig.heads[self.head]
            _, u = rig.scanner.rays(x)
            e = -(u @ pose.R.T)[0]  # from the point toward the head (docs/models.md section 4)
            v = complex(e @ rig.velocity(pts)[0]) if bool(hit[0]) else complex("nan")
            self._los_cache = (key, v)
        return self._los_cache[1]

    def _measure(self) -> None:
        if self._exact:
            v = self._clean_los()
            # the rig's noise model: ldv_sigma_mm_s is the std of the real and of the imaginary part
            v += self.rig.ldv_sigma_mm_s * complex(self.rng.standard_normal(), self.rng.standard_normal())
        else:
            v = complex(self.rig.measure_los(self.head, self._cmd[None, :], rng=self.rng)[0])
        self.measurements += 1
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):  # beam misses the structure
            self._meas = {
                "velocity_amplitude": 0.0,
                "velocity_phase": 0.0,
                "signal_level": 0.0,
                "signal_ok": False,
                "over_range": False,
            }
            return
        amp = abs(v)
        self._meas = {
            "velocity_amplitude": amp,
            "velocity_phase": math.degrees(math.atan2(v.imag, v.real)),
            "signal_level": self.signal_level,
            "signal_ok": True,
            "over_range": amp > 10.0 * self.ldv_range,
        }

    def _update(self, now) -> tuple:
        pos, settled = self._position(now)
        if settled and not self.faults.freeze_counter:
            if self.measure_period_s > 0:
                k = int((now - (self._t_cmd + self.settle_time_s)) / self.measure_period_s)
                if k > self._n_done:
                    self._seq = (self._seq + k - self._n_done) & 0xFFFFFFFF
                    self._n_done = k
                    self._measure()
            else:
                self._seq = (self._seq + 1) & 0xFFFFFFFF
                self._measure()
        return pos, settled

    def values(self, now: float | None = None) -> dict:
        """Return the current engineering values of every mapped quantity (forced faults applied).

        Parameters
        ----------
        now : float, optional
            :func:`time.monotonic` seconds (default: now).

        Returns
        -------
        dict
            Quantity name -> value.
        """
        pos, settled = self._update(time.monotonic() if now is None else now)
        vals = {
            "mirror_x_command": self._cmd[0],
            "mirror_y_command": self._cmd[1],
            "mirror_x_feedback": pos[0],
            "mirror_y_feedback": pos[1],
            "ldv_range": self.ldv_range,
            "reference_frequency": float(self.rig.frequency_hz),
            "sequence_counter": self._seq,
            "scanner_settled": settled,
            "laser_on": True,
            **self._meas,
        }
        vals.update(self.faults.force)
        return vals

    def _fill(self, table, start, registers, now) -> None:
        regs = self.map.in_table(table)
        if table == "input":
            vals = self.values(now)
            for r in regs:
                if r.name in vals:
                    words = encode_value(r, _clip(r, vals[r.name]))
                    registers[r.address - start : r.end - start] = words
            return
        # bit block: 16 bits per register, bit a at register a // 16, LSB first
        _, settled = self._position(now)
        vals = {
            "scanner_settled": settled,
            "laser_on": True,
            "signal_ok": self._meas["signal_ok"],
            "over_range": self._meas["over_range"],
            **self.faults.force,
        }
        for r in regs:
            if r.name in vals:
                k, bit = r.address // 16 - start, r.address % 16
                if vals[r.name]:
                    registers[k] |= 1 << bit
                else:
                    registers[k] &= ~(1 << bit) & 0xFFFF

    # -- serving -----------------------------------------------------------
    async def serve(
        self, host: str = "127.0.0.1", port: int = 0, *, ready: Callable[[int], object] | None = None
    ) -> None:
        """Serve Modbus TCP until :meth:`stop` (or cancellation).

        Parameters
        ----------
        host : str
            Address to listen on.
        port : int
            TCP port (0: an ephemeral one, in :attr:`port` once listening).
        ready : callable, optional
            Called with the port once listening.

        Raises
        ------
        ControllerError
            The address cannot be bound; the message says why.
        """

        def opened(server):
            self.host, self.port = host, server.transport.sockets[0].getsockname()[1]
            return self.port

        await self._serve(
            lambda: TcpServer(self, self.device(), address=(host, int(port))), f"{host}:{port}", opened, ready
        )

    async def serve_serial(
        self, device: str, *, baudrate: int = 19200, ready: Callable[[str], object] | None = None
    ) -> None:
        """Serve Modbus RTU on the serial ``device`` until :meth:`stop`.

        8 data bits, no parity, 1 stop bit. The connection-drop fault does not
        apply to a serial line (an :class:`InputError` when set at start).

        Parameters
        ----------
        device : str
            The serial device (or a pyserial URL).
        baudrate : int
            Line speed, bits/s.
        ready : callable, optional
            Called with the device once it is open.

        Raises
        ------
        ControllerError
            The device cannot be opened; the message says why.
        """
        baudrate = _baudrate(baudrate)
        if self.faults.drop_after is not None:
            raise InputError(
                "the drop_after fault needs a TCP connection; a serial line has none to drop "
                "(use delay_s beyond the client's timeout for lost replies)"
            )

        def opened(server):
            self.serial_port, self.baudrate = str(device), baudrate
            return self.serial_port

        where = f"serial device {device} (RTU, {baudrate} baud)"
        try:
            await self._serve(
                lambda: SerialServer(self, self.device(), framer=FramerType.RTU, port=str(device), baudrate=baudrate),
                where,
                opened,
                ready,
            )
        except ControllerError as exc:
            # pymodbus only logs pyserial's reason; the most common one is cheap to tell
            if "://" not in str(device) and not os.path.exists(device):
                raise ControllerError(f"controller simulator cannot listen on {where}: no such device") from None
            raise exc from None

    async def _serve(self, make_server, where, opened, ready) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self._server = make_server()
        try:
            await self._server.serve_forever(background=True)
        except RuntimeError as exc:
            reason = bind_problem(self._server) or str(exc)
            raise ControllerError(f"controller simulator cannot listen on {where}: {reason}") from None
        address = opened(self._server)
        if ready:
            ready(address)
        try:
            await self._stop.wait()
        finally:
            await self._server.shutdown()

    def start(self, host: str = "127.0.0.1", port: int = 0, *, timeout_s: float = 5.0) -> int:
        """Serve Modbus TCP in a background thread.

        Parameters
        ----------
        host : str
            Address to listen on.
        port : int
            TCP port (0: an ephemeral one).
        timeout_s : float
            Longest wait for the server to listen, seconds.

        Returns
        -------
        int
            The port it listens on.
        """
        self._start_thread(lambda ready: self.serve(host, port, ready=ready), timeout_s)
        return self.port

    def start_serial(self, device: str, *, baudrate: int = 19200, timeout_s: float = 5.0) -> str:
        """Serve Modbus RTU on the serial ``device`` in a background thread.

        Parameters
        ----------
        device : str
            The serial device (or a pyserial URL).
        baudrate : int
            Line speed, bits/s.
        timeout_s : float
            Longest wait for the device to open, seconds.

        Returns
        -------
        str
            The device.

        Examples
        --------
        >>> from sldv_core.modbus._minirig import MiniRig
        >>> sim = ControllerSimulator(MiniRig())
        >>> try:
        ...     sim.start_serial("/nonexistent/ttyUSB9")
        ... except ControllerError as exc:
        ...     print(str(exc).split(": ")[-1])
        no such device
        """
        self._start_thread(lambda ready: self.serve_serial(device, baudrate=baudrate, ready=ready), timeout_s)
        return self.serial_port

    def _start_thread(self, serve, timeout_s) -> None:
        if self._thread is not None:
            raise ControllerError("controller simulator already running")
        ready = threading.Event()
        errors = []

        def main():
            try:
                asyncio.run(serve(lambda address: ready.set()))
            except BaseException as exc:  # reported to the starting thread
                errors.append(exc)
                ready.set()

        self._thread = threading.Thread(target=main, name="sldv-controller-sim", daemon=True)
        self._thread.start()
        if not ready.wait(timeout_s) or errors:
            self._thread = None
            if errors:
                raise errors[0]
            raise ControllerError(f"controller simulator did not start within {timeout_s} s")

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop serving and close every connection (like switching the controller off).

        Parameters
        ----------
        timeout_s : float
            Longest wait for the server's thread to end, seconds.
        """
        if self._thread is None:
            return
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout_s)
        self._thread = None

    def __enter__(self):
        if self._thread is None:
            self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


def _baudrate(value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise InputError(f"baudrate must be a positive integer (bits/s); got {value!r}")
    return int(value)


def _clip(reg, value):
    """Keep simulated (not forced) values inside what the register type can hold."""
    if reg.type == "float32" or not isinstance(value, (int, float)) or isinstance(value, bool):
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return 0
    lo, hi = {
        "uint16": (0, 0xFFFF),
        "int16": (-0x8000, 0x7FFF),
        "uint32": (0, 0xFFFFFFFF),
        "int32": (-0x80000000, 0x7FFFFFFF),
    }[reg.type]
    return min(max(value / reg.scale, lo), hi) * reg.scale
