"""Register map of the scanner/LDV controller: data (TOML), not code.

A map names each quantity, the Modbus table it lives in (``holding``,
``input``, ``coil``, ``discrete``), its 0-based protocol address, its type
(``uint16``, ``int16``, ``uint32``, ``int32``, ``float32`` for register tables,
``bool`` for bit tables), a scale (engineering value = raw * scale), a unit, an
optional valid range (``min``/``max``) and, for 32-bit types, the word order
(``big``: high word at the lower address; ``little``: swapped words).

The pure parts of :mod:`sldv_core.modbus` (this module and :mod:`.codec`) need
no pymodbus.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

try:  # python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from ..exceptions import RegisterMapError

__all__ = [
    "Register",
    "RegisterMap",
    "Block",
    "RegisterMapError",
    "TABLES",
    "TYPES",
    "REQUIRED_QUANTITIES",
    "default_map_path",
]

#: Modbus tables: register tables hold 16-bit words, bit tables single bits.
TABLES = ("holding", "input", "coil", "discrete")
_BIT_TABLES = ("coil", "discrete")
#: type -> number of 16-bit registers (bool: one bit)
TYPES = {"uint16": 1, "int16": 1, "uint32": 2, "int32": 2, "float32": 2, "bool": 1}
_WORD_ORDERS = ("big", "little")

#: quantity -> (allowed tables, allowed types) the client relies on.
REQUIRED_QUANTITIES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "mirror_x_command": (("holding",), ("float32", "int16", "int32", "uint16", "uint32")),
    "mirror_y_command": (("holding",), ("float32", "int16", "int32", "uint16", "uint32")),
    "mirror_x_feedback": (("input", "holding"), ("float32", "int16", "int32", "uint16", "uint32")),
    "mirror_y_feedback": (("input", "holding"), ("float32", "int16", "int32", "uint16", "uint32")),
    "scanner_settled": (("discrete", "coil"), ("bool",)),
    "laser_on": (("discrete", "coil"), ("bool",)),
    "signal_ok": (("discrete", "coil"), ("bool",)),
    "over_range": (("discrete", "coil"), ("bool",)),
    "ldv_range": (("input", "holding"), ("float32", "uint16", "uint32", "int16", "int32")),
    "signal_level": (("input", "holding"), ("float32", "uint16", "uint32", "int16", "int32")),
    "velocity_amplitude": (("input", "holding"), ("float32", "uint16", "uint32", "int16", "int32")),
    "velocity_phase": (("input", "holding"), ("float32", "int16", "int32", "uint16", "uint32")),
    "reference_frequency": (("input", "holding"), ("float32", "uint16", "uint32", "int16", "int32")),
    "sequence_counter": (("input", "holding"), ("uint32", "uint16")),
}

# Modbus limits per request (registers / bits), from the protocol specification.
MAX_READ = {"holding": 125, "input": 125, "coil": 2000, "discrete": 2000}


@dataclass(frozen=True)
class Register:
    """One mapped quantity.

    Parameters
    ----------
    name : str
        The quantity's name (``mirror_x_command``...).
    table : {"holding", "input", "coil", "discrete"}
        The Modbus table it lives in.
    address : int
        0-based protocol address of the first register (or bit).
    type : {"uint16", "int16", "uint32", "int32", "float32", "bool"}
    scale : float
        Engineering value = raw * scale.
    unit : str
        Unit of the engineering value.
    word_order : {"big", "little"}
        Order of the two words of a 32-bit quantity.
    min, max : float
        Valid range of the engineering value (NaN and values outside are flagged).
    description : str
        What it is, in words.
    """

    name: str
    table: str
    address: int
    type: str
    scale: float = 1.0
    unit: str = ""
    word_order: str = "big"
    min: float = -math.inf
    max: float = math.inf
    description: str = ""

    @property
    def width(self) -> int:
        """Number of registers (or bits) the quantity occupies."""
        return TYPES[self.type]

    @property
    def end(self) -> int:
        """One past the last address used."""
        return self.address + self.width

    @property
    def is_bit(self) -> bool:
        """Whether the quantity is a coil or a discrete input (one bit), not registers."""
        return self.table in _BIT_TABLES


@dataclass(frozen=True)
class Block:
    """A contiguous address range of one table, read in a single request.

    Parameters
    ----------
    table : {"holding", "input", "coil", "discrete"}
        The Modbus table.
    address : int
        First address, 0-based.
    count : int
        Registers (or bits) in the range.
    names : tuple of str
        The quantities in it, by address.
    """

    table: str
    address: int
    count: int
    names: tuple = ()


@dataclass(frozen=True)
class RegisterMap:
    """A validated register map.

    Parameters
    ----------
    registers : tuple of Register
        The mapped quantities (checked: no overlaps, every required quantity, types that fit their tables).
    name : str
        The map's name.
    device_id : int
        The Modbus unit id of the controller, 0..255.
    source : str
        Where the map came from, for messages (a file name).

    Raises
    ------
    RegisterMapError
        The map is not valid; the message names the entry.

    Examples
    --------
    >>> m = RegisterMap.default()
    >>> m["mirror_x_command"].table, m["mirror_x_command"].address, m["mirror_x_command"].type
    ('holding', 0, 'float32')
    >>> [(b.table, b.address, b.count) for b in m.blocks()]
    [('holding', 0, 4), ('input', 0, 15), ('discrete', 0, 4)]
    >>> m.with_word_order("little")["sequence_counter"].word_order
    'little'
    """

    registers: tuple
    name: str = "custom"
    device_id: int = 1
    source: str = "register map"
    _by_name: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_name", {r.name: r for r in self.registers})
        _validate(self)

    # -- access ---------------------------------------------------------
    def __getitem__(self, name: str) -> Register:
        try:
            return self._by_name[name]
        except KeyError:
            raise RegisterMapError(f"{self.source}: no quantity named {name!r} in the map") from None

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __iter__(self):
        return iter(self.registers)

    @property
    def names(self) -> list[str]:
        """The quantities' names, in the map's order."""
        return [r.name for r in self.registers]

    def in_table(self, table: str) -> list[Register]:
        """Return the registers of one table, sorted by address.

        Parameters
        ----------
        table : {"holding", "input", "coil", "discrete"}
            The Modbus table.

        Returns
        -------
        list of Register
            Empty when the map has none in that table.
        """
        return sorted((r for r in self.registers if r.table == table), key=lambda r: r.address)

    def blocks(self, names: Iterable[str] | None = None, *, tables: Iterable[str] | None = None) -> list[Block]:
        """Coalesce the quantities into as few read requests as the map allows.

        Quantities whose address ranges touch are merged into one block (never
        across a gap: a gap may be an unmapped, illegal address on the device),
        and a block never exceeds the protocol's per-request limit.

        Parameters
        ----------
        names : iterable of str, optional
            Quantities to cover (default: all).
        tables : iterable of str, optional
            Restrict to these tables.

        Returns
        -------
        list of Block
            By table (holding, input, coil, discrete), then by address.
        """
        wanted = set(self.names if names is None else names)
        for n in wanted:
            self[n]  # raises naming the unknown quantity
        out = []
        for table in TABLES:
            if tables is not None and table not in tables:
                continue
            regs = [r for r in self.in_table(table) if r.name in wanted]
            cur: list = []
            for r in regs:
                if cur and (r.address != cur[-1].end or r.end - cur[0].address > MAX_READ[table]):
                    out.append(_block(table, cur))
                    cur = []
                cur.append(r)
            if cur:
                out.append(_block(table, cur))
        return out

    # -- construction ---------------------------------------------------
    @classmethod
    def default(cls) -> RegisterMap:
        """Load the documented default map shipped with sldv (``default_map.toml``).

        Returns
        -------
        RegisterMap
            The default map.
        """
        return cls.load(default_map_path())

    @classmethod
    def load(cls, path: str | os.PathLike) -> RegisterMap:
        """Read a TOML register map file; errors name the file and the entry.

        Parameters
        ----------
        path : str or path-like
            The TOML file.

        Returns
        -------
        RegisterMap
            The map, with ``source`` the file's name.

        Raises
        ------
        RegisterMapError
            The file cannot be read, is not TOML, or is not a valid map.
        """
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except IsADirectoryError:
            raise RegisterMapError(f"cannot read register map {p}: is a folder, not a register map file") from None
        except OSError as exc:
            raise RegisterMapError(f"cannot read register map {p}: {exc.strerror or exc}") from None
        except UnicodeDecodeError as exc:
            raise RegisterMapError(f"register map {p} is not UTF-8 text: {exc}") from None
        return cls.from_toml(text, source=str(p))

    @classmethod
    def from_toml(cls, text: str, *, source: str = "register map") -> RegisterMap:
        """Parse a TOML register map (see ``default_map.toml`` for the layout).

        Parameters
        ----------
        text : str
            The TOML text.
        source : str
            Where it came from, for messages.

        Returns
        -------
        RegisterMap
            The map.

        Raises
        ------
        RegisterMapError
            Not TOML, or not a valid map.
        """
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise RegisterMapError(f"{source}: not valid TOML: {exc}") from None
        return cls.from_dict(data, source=source)

    @classmethod
    def from_dict(cls, data: dict, *, source: str = "register map") -> RegisterMap:
        """Build a map from the parsed TOML structure (``[map]`` + ``[[register]]``).

        Parameters
        ----------
        data : dict
            The parsed TOML.
        source : str
            Where it came from, for messages.

        Returns
        -------
        RegisterMap
            The map.

        Raises
        ------
        RegisterMapError
            Not a valid map; the message names the entry.
        """
        if not isinstance(data, dict):
            raise RegisterMapError(f"{source}: expected a table at the top level")
        head = data.get("map", {})
        unknown = set(data) - {"map", "register"}
        if unknown:
            raise RegisterMapError(
                f"{source}: unknown top-level key(s) {sorted(unknown)}; expected [map] and [[register]]"
            )
        if not isinstance(head, dict):
            raise RegisterMapError(f"{source}: [map] must be a table")
        word_order = head.get("word_order", "big")
        if word_order not in _WORD_ORDERS:
            raise RegisterMapError(f"{source}: [map] word_order must be 'big' or 'little', not {word_order!r}")
        device_id = head.get("device_id", 1)
        if not isinstance(device_id, int) or isinstance(device_id, bool) or not 0 <= device_id <= 255:
            raise RegisterMapError(f"{source}: [map] device_id must be an integer 0..255, not {device_id!r}")
        entries = data.get("register", [])
        if not isinstance(entries, list) or not entries:
            raise RegisterMapError(f"{source}: no [[register]] entries")
        regs = []
        for i, e in enumerate(entries):
            regs.append(_parse_entry(e, i, word_order, source))
        return cls(tuple(regs), name=str(head.get("name", "custom")), device_id=device_id, source=source)

    def with_word_order(self, word_order: str) -> RegisterMap:
        """Return the same map with every 32-bit quantity in ``word_order``.

        Parameters
        ----------
        word_order : {"big", "little"}
            ``big`` puts the high word at the lower address.

        Returns
        -------
        RegisterMap
            A new map.
        """
        if word_order not in _WORD_ORDERS:
            raise RegisterMapError(f"word_order must be 'big' or 'little', not {word_order!r}")
        regs = tuple(replace(r, word_order=word_order) for r in self.registers)
        return RegisterMap(regs, name=self.name, device_id=self.device_id, source=self.source)

    def to_toml(self) -> str:
        """Write the map as TOML text (it round-trips through :meth:`from_toml`).

        Returns
        -------
        str
            The TOML text.
        """
        lines = ["[map]", f'name = "{self.name}"', "version = 1", f"device_id = {self.device_id}", ""]
        for r in self.registers:
            lines += [
                "[[register]]",
                f'name = "{r.name}"',
                f'table = "{r.table}"',
                f"address = {r.address}",
                f'type = "{r.type}"',
                f"scale = {r.scale!r}",
                f'unit = "{r.unit}"',
                f'word_order = "{r.word_order}"',
            ]
            if math.isfinite(r.min):
                lines.append(f"min = {r.min!r}")
            if math.isfinite(r.max):
                lines.append(f"max = {r.max!r}")
            if r.description:
                lines.append(f"description = {_toml_string(r.description)}")
            lines.append("")
        return "\n".join(lines)


def default_map_path() -> Path:
    """Return the path of the shipped default map.

    Returns
    -------
    pathlib.Path
        ``default_map.toml`` beside this module.
    """
    return Path(__file__).with_name("default_map.toml")


def _toml_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _block(table: str, regs: list) -> Block:
    return Block(table, regs[0].address, regs[-1].end - regs[0].address, tuple(r.name for r in regs))


_KEYS = {"name", "table", "address", "type", "scale", "unit", "word_order", "min", "max", "description"}


def _parse_entry(e, i: int, word_order: str, source: str) -> Register:
    label = f"{source}: register entry {i + 1}"
    if not isinstance(e, dict):
        raise RegisterMapError(f"{label}: must be a table")
    name = e.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise RegisterMapError(f"{label}: 'name' must be an identifier-like string, got {name!r}")
    label = f"{source}: register {name!r}"
    extra = set(e) - _KEYS
    if extra:
        raise RegisterMapError(f"{label}: unknown key(s) {sorted(extra)}")
    table = e.get("table")
    if table not in TABLES:
        raise RegisterMapError(f"{label}: table must be one of {', '.join(TABLES)}; got {table!r}")
    typ = e.get("type")
    if typ not in TYPES:
        raise RegisterMapError(f"{label}: unknown type {typ!r}; known: {', '.join(TYPES)}")
    if (typ == "bool") != (table in _BIT_TABLES):
        raise RegisterMapError(
            f"{label}: type {typ!r} does not fit table {table!r} "
            "(bool goes with coil/discrete, numeric types with holding/input)"
        )
    addr = e.get("address")
    if not isinstance(addr, int) or isinstance(addr, bool) or not 0 <= addr <= 65535 - TYPES[typ] + 1:
        raise RegisterMapError(f"{label}: address must be an integer 0..65535 that fits the type, got {addr!r}")
    scale = e.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale == 0:
        raise RegisterMapError(f"{label}: scale must be a finite non-zero number, got {scale!r}")
    wo = e.get("word_order", word_order)
    if wo not in _WORD_ORDERS:
        raise RegisterMapError(f"{label}: word_order must be 'big' or 'little', not {wo!r}")
    lo, hi = e.get("min", -math.inf), e.get("max", math.inf)
    for key, val in (("min", lo), ("max", hi)):
        if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isnan(val):
            raise RegisterMapError(f"{label}: {key} must be a number, got {val!r}")
    if lo > hi:
        raise RegisterMapError(f"{label}: min {lo} is above max {hi}")
    unit, desc = e.get("unit", ""), e.get("description", "")
    if not isinstance(unit, str) or not isinstance(desc, str):
        raise RegisterMapError(f"{label}: unit and description must be strings")
    return Register(name, table, addr, typ, float(scale), unit, wo, float(lo), float(hi), desc)


def _validate(m: RegisterMap) -> None:
    seen: dict = {}
    for r in m.registers:
        if r.name in seen:
            raise RegisterMapError(f"{m.source}: register {r.name!r} is defined twice")
        seen[r.name] = r
    for table in TABLES:
        regs = m.in_table(table)
        for a, b in zip(regs, regs[1:]):
            if b.address < a.end:
                raise RegisterMapError(
                    f"{m.source}: register {b.name!r} ({table} {b.address}..{b.end - 1}) overlaps "
                    f"{a.name!r} ({table} {a.address}..{a.end - 1})"
                )
    missing = [q for q in REQUIRED_QUANTITIES if q not in seen]
    if missing:
        raise RegisterMapError(
            f"{m.source}: missing required quantit{'y' if len(missing) == 1 else 'ies'} {', '.join(missing)}"
        )
    for q, (tables, types) in REQUIRED_QUANTITIES.items():
        r = seen[q]
        if r.table not in tables or r.type not in types:
            raise RegisterMapError(
                f"{m.source}: register {q!r} must be in table {'/'.join(tables)} with type "
                f"{'/'.join(types)}; got {r.table} {r.type}"
            )
