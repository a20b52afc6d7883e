"""Register map and codec of the Modbus link: pure, no pymodbus (runs on Debian's python too)."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sldv_core.exceptions import FileFormatError, InputError
from sldv_core.modbus import (
    Register,
    RegisterMap,
    RegisterMapError,
    decode_block,
    decode_value,
    encode,
    encode_value,
    out_of_range,
    table_image,
)
from sldv_core.modbus.regmap import REQUIRED_QUANTITIES

DEFAULT = RegisterMap.default()


def _toml(entries: str, head: str = "[map]\nname = 't'\n") -> str:
    base = DEFAULT.to_toml().split("\n[[register]]", 1)[1]
    return head + "\n[[register]]" + base + entries


# ---------------------------------------------------------------- default map
def test_default_map_has_every_required_quantity_with_documented_layout():
    assert set(REQUIRED_QUANTITIES) <= set(DEFAULT.names)
    r = DEFAULT["mirror_x_command"]
    assert (r.table, r.address, r.type, r.unit) == ("holding", 0, "float32", "V")
    assert DEFAULT["mirror_y_feedback"].table == "input"
    assert DEFAULT["sequence_counter"].type == "uint32"
    assert DEFAULT["scanner_settled"].table == "discrete"
    assert DEFAULT["signal_level"].scale == 0.1


def test_default_map_reads_in_one_request_per_table():
    blocks = DEFAULT.blocks()
    assert [(b.table, b.address, b.count) for b in blocks] == [("holding", 0, 4), ("input", 0, 15), ("discrete", 0, 4)]
    assert sum(len(b.names) for b in blocks) == len(DEFAULT.names)


def test_to_toml_round_trips():
    again = RegisterMap.from_toml(DEFAULT.to_toml())
    assert again.registers == DEFAULT.registers


def test_blocks_split_at_gaps_and_at_the_protocol_limit():
    text = _toml("""
[[register]]
name = "extra_a"
table = "holding"
address = 10
type = "uint16"

[[register]]
name = "extra_b"
table = "holding"
address = 11
type = "float32"

[[register]]
name = "far"
table = "holding"
address = 200
type = "uint16"
""")
    m = RegisterMap.from_toml(text)
    hold = [(b.address, b.count, b.names) for b in m.blocks(tables=["holding"])]
    assert hold == [
        (0, 4, ("mirror_x_command", "mirror_y_command")),
        (10, 3, ("extra_a", "extra_b")),
        (200, 1, ("far",)),
    ]
    regs = tuple(Register(f"r{k}", "input", k, "uint16") for k in range(300))
    big = RegisterMap(
        regs
        + tuple(r for r in DEFAULT.registers if r.table != "input")
        + tuple(
            Register(r.name, r.table, r.address + 1000, r.type, r.scale, r.unit)
            for r in DEFAULT.registers
            if r.table == "input"
        )
    )
    counts = [b.count for b in big.blocks(tables=["input"])]
    assert max(counts) <= 125 and sum(counts[:3]) == 300


# ---------------------------------------------------------------- map errors
def test_overlapping_addresses_are_rejected_naming_both_entries():
    text = _toml('\n[[register]]\nname = "clash"\ntable = "input"\naddress = 9\ntype = "uint16"\n')
    with pytest.raises(RegisterMapError, match=r"'clash' \(input 9..9\) overlaps 'sequence_counter' \(input 8..9\)"):
        RegisterMap.from_toml(text)


def test_unknown_type_is_rejected_naming_the_entry():
    text = _toml('\n[[register]]\nname = "temp"\ntable = "input"\naddress = 40\ntype = "float16"\n')
    with pytest.raises(RegisterMapError, match=r"register 'temp': unknown type 'float16'"):
        RegisterMap.from_toml(text)


def test_missing_required_quantity_is_rejected_naming_it():
    text = DEFAULT.to_toml()
    start = text.index('[[register]]\nname = "velocity_phase"')
    end = text.index("[[register]]", start + 5)
    with pytest.raises(RegisterMapError, match=r"missing required quantity velocity_phase$"):
        RegisterMap.from_toml(text[:start] + text[end:])


@pytest.mark.parametrize(
    "entry, message",
    [
        ('name = "x"\ntable = "holding"\naddress = 50\ntype = "bool"', "does not fit table 'holding'"),
        ('name = "x"\ntable = "fifo"\naddress = 50\ntype = "uint16"', "table must be one of"),
        ('name = "x"\ntable = "input"\naddress = -1\ntype = "uint16"', "address must be an integer"),
        ('name = "x"\ntable = "input"\naddress = 50\ntype = "uint16"\nscale = 0', "scale must be a finite non-zero"),
        ('name = "x"\ntable = "input"\naddress = 50\ntype = "uint32"\nword_order = "middle"', "word_order"),
        ('name = "x"\ntable = "input"\naddress = 50\ntype = "uint16"\ncolour = 1', "unknown key"),
        ('name = "mirror_x_command"\ntable = "input"\naddress = 50\ntype = "uint16"', "defined twice"),
    ],
)
def test_malformed_entries_are_rejected(entry, message):
    with pytest.raises(RegisterMapError, match=message):
        RegisterMap.from_toml(_toml("\n[[register]]\n" + entry + "\n"))


def test_required_quantity_in_the_wrong_table_is_rejected():
    text = DEFAULT.to_toml().replace(
        'name = "scanner_settled"\ntable = "discrete"', 'name = "scanner_settled"\ntable = "coil"', 1
    )
    RegisterMap.from_toml(text)  # a coil is allowed for a status bit
    text = DEFAULT.to_toml().replace(
        'name = "mirror_x_command"\ntable = "holding"\naddress = 0',
        'name = "mirror_x_command"\ntable = "input"\naddress = 50',
        1,
    )
    with pytest.raises(RegisterMapError, match="'mirror_x_command' must be in table holding"):
        RegisterMap.from_toml(text)


def test_bad_files_raise_file_format_errors(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("[map\nname=", encoding="utf-8")
    with pytest.raises(FileFormatError, match=r"m.toml: not valid TOML"):
        RegisterMap.load(p)
    with pytest.raises(RegisterMapError, match="cannot read register map"):
        RegisterMap.load(tmp_path / "missing.toml")
    with pytest.raises(RegisterMapError, match=r"no quantity named 'nope'"):
        DEFAULT["nope"]


# ---------------------------------------------------------------- codec
def test_float32_word_orders_by_hand():
    hi, lo = struct.unpack(">HH", struct.pack(">f", -30.25))
    big = Register("p", "input", 0, "float32")
    little = Register("p", "input", 0, "float32", word_order="little")
    assert encode_value(big, -30.25) == [hi, lo]
    assert encode_value(little, -30.25) == [lo, hi]
    assert decode_value(little, [lo, hi]) == -30.25
    assert decode_value(big, [lo, hi]) != -30.25


def test_uint32_carries_into_the_high_word():
    assert encode_value(Register("c", "input", 0, "uint32"), 65536) == [1, 0]
    assert encode_value(Register("c", "input", 0, "uint32", word_order="little"), 65536) == [0, 1]


@settings(max_examples=200, deadline=None)
@given(
    typ=st.sampled_from(["uint16", "int16", "uint32", "int32"]),
    order=st.sampled_from(["big", "little"]),
    data=st.data(),
)
def test_integer_round_trip(typ, order, data):
    lo, hi = {"uint16": (0, 65535), "int16": (-32768, 32767), "uint32": (0, 2**32 - 1), "int32": (-(2**31), 2**31 - 1)}[
        typ
    ]
    n = data.draw(st.integers(lo, hi))
    reg = Register("q", "holding", 0, typ, word_order=order)
    words = encode_value(reg, n)
    assert len(words) == reg.width and all(0 <= w <= 0xFFFF for w in words)
    assert decode_value(reg, words) == n


@settings(max_examples=200, deadline=None)
@given(x=st.floats(width=32, allow_nan=False), order=st.sampled_from(["big", "little"]))
def test_float32_round_trip_is_exact(x, order):
    reg = Register("q", "input", 0, "float32", word_order=order)
    assert decode_value(reg, encode_value(reg, x)) == x


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-1e30, 1e30).filter(lambda v: v == 0 or abs(v) > 1e-30), scale=st.sampled_from([0.5, 0.001, 4.0]))
def test_scaled_float32_round_trip(x, scale):
    reg = Register("q", "input", 0, "float32", scale=scale)
    assert decode_value(reg, encode_value(reg, x)) == pytest.approx(x, rel=1e-6)


@settings(max_examples=100, deadline=None)
@given(level=st.floats(0, 100))
def test_scaled_uint16_is_exact_to_half_a_count(level):
    reg = DEFAULT["signal_level"]
    assert abs(decode_value(reg, encode_value(reg, level)) - level) <= 0.05 + 1e-9


def test_nan_survives_float32_and_is_flagged():
    reg = DEFAULT["velocity_amplitude"]
    v = decode_value(reg, encode_value(reg, float("nan")))
    assert math.isnan(v)
    assert out_of_range(DEFAULT, {"velocity_amplitude": v, "signal_level": 50.0}) == ["velocity_amplitude is NaN"]


def test_integer_overflow_names_the_entry():
    with pytest.raises(InputError, match=r"register 'signal_level': 7000 % \(raw 70000\) is outside the uint16"):
        encode_value(DEFAULT["signal_level"], 7000)
    with pytest.raises(InputError, match="'sequence_counter': nan cannot be stored"):
        encode_value(DEFAULT["sequence_counter"], float("nan"))
    with pytest.raises(InputError, match="is not a 16-bit register value"):
        decode_value(DEFAULT["signal_level"], [70000])


def test_encode_then_decode_whole_map_both_word_orders():
    values = {
        "mirror_x_feedback": 1.25,
        "mirror_y_feedback": -3.5,
        "ldv_range": 100.0,
        "reference_frequency": 45.5,
        "sequence_counter": 70000,
        "velocity_amplitude": 12.5,
        "velocity_phase": -30.25,
        "signal_level": 87.3,
    }
    for order in ("big", "little"):
        m = DEFAULT.with_word_order(order)
        img = table_image(m, "input", values)
        block = m.blocks(tables=["input"])[0]
        out = decode_block(m, block, img)
        assert out["sequence_counter"] == 70000
        assert out["signal_level"] == pytest.approx(87.3)
        assert {k: out[k] for k in values if k != "signal_level"} == {
            k: v for k, v in values.items() if k != "signal_level"
        }
        counter_words = img[8:10]
        assert counter_words == ([1, 4464] if order == "big" else [4464, 1])
    assert encode(DEFAULT, {"laser_on": 1})["discrete"] == {1: True}
