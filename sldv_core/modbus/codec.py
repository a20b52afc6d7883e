"""Pure codec: engineering values <-> Modbus registers, following a :class:`RegisterMap`.

No I/O and no pymodbus. Registers are 16-bit unsigned ints, bits are bools;
each 16-bit word is big-endian on the wire (Modbus), 32-bit quantities take two
words in the entry's word order.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from ..exceptions import InputError
from .regmap import Block, Register, RegisterMap

__all__ = ["encode_value", "decode_value", "encode", "decode_block", "table_image", "out_of_range"]

_STRUCT = {"uint16": ">H", "int16": ">h", "uint32": ">I", "int32": ">i", "float32": ">f"}
_INT_LIMITS = {
    "uint16": (0, 0xFFFF),
    "int16": (-0x8000, 0x7FFF),
    "uint32": (0, 0xFFFFFFFF),
    "int32": (-0x80000000, 0x7FFFFFFF),
}


def encode_value(reg: Register, value: float | bool) -> list[int] | list[bool]:
    """Encode one engineering value into the entry's registers (or one bit).

    Parameters
    ----------
    reg : Register
        The map's entry for the quantity.
    value : float, int or bool
        In the entry's unit; divided by ``reg.scale`` to get the raw value.

    Returns
    -------
    list of int or list of bool
        The registers (0..65535, in the entry's word order), or one bool for a bit table.

    Raises
    ------
    InputError
        When the raw value does not fit the type (naming the entry).

    Examples
    --------
    >>> from sldv_core.modbus.regmap import Register
    >>> encode_value(Register("x", "holding", 0, "float32"), 1.5)
    [16320, 0]
    >>> encode_value(Register("x", "holding", 0, "float32", word_order="little"), 1.5)
    [0, 16320]
    >>> encode_value(Register("lvl", "input", 0, "uint16", scale=0.1), 42.0)
    [420]
    >>> encode_value(Register("n", "input", 0, "int16"), -2)
    [65534]
    """
    if reg.is_bit:
        return [bool(value)]
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"register {reg.name!r}: value {value!r} is not a number") from None
    raw = x / reg.scale
    if reg.type == "float32":
        try:
            data = struct.pack(">f", raw)
        except OverflowError:
            raise InputError(f"register {reg.name!r}: {x} {reg.unit} does not fit a float32") from None
    else:
        if not math.isfinite(raw):
            raise InputError(f"register {reg.name!r}: {x} cannot be stored in a {reg.type}")
        n = int(round(raw))
        lo, hi = _INT_LIMITS[reg.type]
        if not lo <= n <= hi:
            raise InputError(
                f"register {reg.name!r}: {x:g} {reg.unit} (raw {n}) is outside the {reg.type} range {lo}..{hi}"
            )
        data = struct.pack(_STRUCT[reg.type], n)
    words = [int.from_bytes(data[i : i + 2], "big") for i in range(0, len(data), 2)]
    if reg.word_order == "little":
        words.reverse()
    return words


def decode_value(reg: Register, words: Sequence[int] | Sequence[bool]) -> float | int | bool:
    """Decode the entry's registers (or one bit) into the engineering value.

    Integers with scale 1 stay ints; everything else is a float. NaN and
    infinities in float32 registers are returned as they are (see
    :func:`out_of_range`).

    Parameters
    ----------
    reg : Register
        The map's entry for the quantity.
    words : sequence of int, or of bool
        Its registers as read (``reg.width`` of them), or its bit.

    Returns
    -------
    float, int or bool
        The engineering value, in the entry's unit.

    Raises
    ------
    InputError
        Not ``reg.width`` words, or a word that is not 0..65535.

    Examples
    --------
    >>> from sldv_core.modbus.regmap import Register
    >>> decode_value(Register("x", "holding", 0, "float32"), [16320, 0])
    1.5
    >>> decode_value(Register("c", "input", 0, "uint32", word_order="little"), [2, 1])
    65538
    >>> decode_value(Register("lvl", "input", 0, "uint16", scale=0.1), [420])
    42.0
    """
    if reg.is_bit:
        return bool(words[0])
    w = list(words)
    if len(w) != reg.width:
        raise InputError(f"register {reg.name!r}: expected {reg.width} word(s), got {len(w)}")
    for v in w:
        if not isinstance(v, int) or not 0 <= v <= 0xFFFF:
            raise InputError(f"register {reg.name!r}: {v!r} is not a 16-bit register value")
    if reg.word_order == "little":
        w.reverse()
    data = b"".join(v.to_bytes(2, "big") for v in w)
    raw = struct.unpack(_STRUCT[reg.type], data)[0]
    if reg.type != "float32" and reg.scale == 1.0:
        return raw
    return raw * reg.scale


def encode(rmap: RegisterMap, values: dict[str, float | bool]) -> dict[str, dict[int, int | bool]]:
    """Encode several quantities into the words (or bits) they occupy.

    Parameters
    ----------
    rmap : RegisterMap
        The map.
    values : dict
        Quantity name -> engineering value.

    Returns
    -------
    dict
        ``{table: {address: word_or_bit}}``.

    Examples
    --------
    >>> from sldv_core.modbus.regmap import RegisterMap
    >>> img = encode(RegisterMap.default(), {"mirror_x_command": 1.5, "scanner_settled": True})
    >>> img["holding"], img["discrete"]
    ({0: 16320, 1: 0}, {0: True})
    """
    out: dict = {}
    for name, value in values.items():
        reg = rmap[name]
        for k, w in enumerate(encode_value(reg, value)):
            out.setdefault(reg.table, {})[reg.address + k] = w
    return out


def decode_block(
    rmap: RegisterMap, block: Block, words: Sequence[int] | Sequence[bool]
) -> dict[str, float | int | bool]:
    """Decode the words of one read block into ``{name: value}``.

    Parameters
    ----------
    rmap : RegisterMap
        The map the block belongs to.
    block : Block
        One of ``rmap.blocks()``.
    words : sequence of int, or of bool
        The block's registers (or bits) as read, at least ``block.count``.

    Returns
    -------
    dict
        Quantity name -> engineering value, for every quantity of the block.

    Examples
    --------
    >>> from sldv_core.modbus.regmap import RegisterMap
    >>> m = RegisterMap.default()
    >>> b = m.blocks(["mirror_x_command", "mirror_y_command"])[0]
    >>> decode_block(m, b, [16320, 0, 49152, 0])
    {'mirror_x_command': 1.5, 'mirror_y_command': -2.0}
    """
    words = list(words)
    if len(words) < block.count:
        raise InputError(f"{block.table} block at {block.address}: expected {block.count} values, got {len(words)}")
    out = {}
    for name in block.names:
        reg = rmap[name]
        k = reg.address - block.address
        out[name] = decode_value(reg, words[k : k + reg.width])
    return out


def table_image(
    rmap: RegisterMap, table: str, values: dict[str, float | bool], *, start: int = 0, count: int | None = None
) -> list[int] | list[bool]:
    """Build the register (or bit) image of one table, unmapped addresses 0.

    Parameters
    ----------
    rmap : RegisterMap
        The map.
    table : {"holding", "input", "coil", "discrete"}
        The Modbus table.
    values : dict
        Quantity name -> engineering value; quantities not given stay 0.
    start : int
        First address of the image.
    count : int, optional
        Length of the image (default: up to the last mapped address of the table).

    Returns
    -------
    list of int or list of bool
        One word (or bit) per address from ``start``.

    Examples
    --------
    >>> from sldv_core.modbus.regmap import RegisterMap
    >>> table_image(RegisterMap.default(), "discrete", {"laser_on": True, "signal_ok": True})
    [False, True, True, False]
    """
    regs = rmap.in_table(table)
    if count is None:
        count = (max(r.end for r in regs) - start) if regs else 0
    bit = table in ("coil", "discrete")
    img: list = [False if bit else 0] * count
    for r in regs:
        if r.name not in values:
            continue
        for k, w in enumerate(encode_value(r, values[r.name])):
            if 0 <= r.address + k - start < count:
                img[r.address + k - start] = w
    return img


def out_of_range(rmap: RegisterMap, values: dict[str, float | bool]) -> list[str]:
    """List the decoded values that are NaN, infinite or outside their ``min``..``max``.

    Parameters
    ----------
    rmap : RegisterMap
        The map with the valid ranges.
    values : dict
        Quantity name -> decoded value (bits are never out of range).

    Returns
    -------
    list of str
        One reason per bad value, naming the quantity; empty when all are fine.

    Examples
    --------
    >>> from sldv_core.modbus.regmap import RegisterMap
    >>> out_of_range(RegisterMap.default(), {"signal_level": 250.0, "velocity_amplitude": float("nan")})
    ['signal_level = 250 % outside 0..100', 'velocity_amplitude is NaN']
    """
    bad = []
    for name, v in values.items():
        reg = rmap[name]
        if reg.is_bit:
            continue
        if isinstance(v, float) and math.isnan(v):
            bad.append(f"{name} is NaN")
        elif isinstance(v, float) and math.isinf(v):
            bad.append(f"{name} is infinite")
        elif not reg.min <= v <= reg.max:
            bad.append(f"{name} = {v:g} {reg.unit} outside {reg.min:g}..{reg.max:g}".replace("  ", " "))
    return bad
