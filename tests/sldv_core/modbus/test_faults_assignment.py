"""A bad fault value set on a running controller simulator is refused at assignment, by name.

Before, the value was stored and every later request tripped over it inside the
server, which answered Modbus exception 4 (server device failure).
"""

from __future__ import annotations

import pytest

pytest.importorskip("pymodbus")  # Debian's python3 (ParaView's) has none: skip there

from sldv_core.exceptions import InputError
from sldv_core.modbus.client import ScannerController
from sldv_core.modbus.options import ControllerOptions
from sldv_core.modbus.server import Faults

BAD = [
    ("delay_s", -1.0, "delay_s must be a finite number of seconds >= 0; got -1.0"),
    ("delay_s", float("nan"), "delay_s must be a finite number of seconds >= 0; got nan"),
    ("delay_s", "1", "delay_s must be a finite number of seconds >= 0; got '1'"),
    ("delay_every", 0, "delay_every must be an integer >= 1; got 0"),
    ("exception_every", 2.5, "exception_every must be an integer >= 1; got 2.5"),
    ("drop_after", -1, "drop_after must be an integer >= 0; got -1"),
    ("exception_code", 99, "exception_code must be a Modbus exception code (1, 2, 3, 4, 5, 6, 7, 8, 10, 11); got 99"),
    ("exception_table", "coils", "exception_table must be coil, discrete, holding or input; got 'coils'"),
]


@pytest.mark.parametrize("name, value, message", BAD)
def test_a_bad_fault_set_while_running_is_refused_and_the_server_keeps_answering(start_sim, name, value, message):
    sim = start_sim(faults=Faults())
    before = getattr(sim.faults, name)
    with pytest.raises(InputError) as err:
        setattr(sim.faults, name, value)
    assert str(err.value) == message
    assert getattr(sim.faults, name) == before  # the old value is kept
    with ScannerController("127.0.0.1", sim.port, options=ControllerOptions(timeout_s=2.0, retries=0)) as ctl:
        snap = ctl.snapshot()
    assert snap["sequence_counter"] >= 0


def test_a_good_fault_set_while_running_takes_effect(start_sim):
    sim = start_sim(faults=Faults())
    sim.faults.exception_code = 6
    sim.faults.exception_table = "input"
    assert (sim.faults.exception_code, sim.faults.exception_table) == (6, "input")
    assert sim.faults == Faults(exception_code=6, exception_table="input")
