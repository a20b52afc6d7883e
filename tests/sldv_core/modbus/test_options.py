"""ControllerOptions and SimulatorOptions: checked when made (by type and message), frozen, no pymodbus needed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sldv_core import InputError
from sldv_core.modbus import ControllerOptions, SimulatorOptions


def test_controller_defaults_and_normalised_values():
    opt = ControllerOptions()
    assert (opt.timeout_s, opt.retries, opt.backoff_s, opt.max_backoff_s, opt.baudrate) == (1.0, 3, 0.05, 1.0, 19200)
    assert (opt.tolerance_v, opt.settle_timeout_s, opt.measure_timeout_s) == (0.01, 5.0, 5.0)
    assert (opt.poll_interval_s, opt.bad_retries) == (0.0005, 2)
    opt = ControllerOptions(timeout_s=np.float32(0.5), retries=np.int64(1), settle_timeout_s=2)
    assert type(opt.timeout_s) is float and type(opt.retries) is int and opt.settle_timeout_s == 2.0


def test_frozen_and_replace_checks_again():
    for opt in (ControllerOptions(), SimulatorOptions()):
        with pytest.raises(dataclasses.FrozenInstanceError):
            opt.seed = 3  # not even a field: nothing can be set on it
    opt = ControllerOptions(retries=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opt.retries = 5
    assert dataclasses.replace(opt, retries=5).retries == 5
    with pytest.raises(InputError, match=r"^ControllerOptions.timeout_s must be a finite number > 0; got 0$"):
        dataclasses.replace(opt, timeout_s=0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(timeout_s=0), "ControllerOptions.timeout_s must be a finite number > 0; got 0"),
        (dict(timeout_s=-1.0), "ControllerOptions.timeout_s must be a finite number > 0; got -1.0"),
        (dict(timeout_s=math.inf), "ControllerOptions.timeout_s must be a finite number > 0; got inf"),
        (dict(timeout_s="1"), "ControllerOptions.timeout_s must be a finite number > 0; got '1'"),
        (dict(timeout_s=True), "ControllerOptions.timeout_s must be a finite number > 0; got True"),
        (dict(retries=-1), "ControllerOptions.retries must be an integer >= 0; got -1"),
        (dict(retries=1.5), "ControllerOptions.retries must be an integer >= 0; got 1.5"),
        (dict(bad_retries=None), "ControllerOptions.bad_retries must be an integer >= 0; got None"),
        (dict(baudrate=0), "ControllerOptions.baudrate must be an integer >= 1 (bits/s); got 0"),
        (dict(baudrate=9600.0), "ControllerOptions.baudrate must be an integer >= 1 (bits/s); got 9600.0"),
        (dict(backoff_s=-0.1), "ControllerOptions.backoff_s must be a finite number >= 0; got -0.1"),
        (dict(max_backoff_s=math.nan), "ControllerOptions.max_backoff_s must be a finite number >= 0; got nan"),
        (dict(tolerance_v=0), "ControllerOptions.tolerance_v must be a finite number > 0; got 0"),
        (dict(settle_timeout_s=-5), "ControllerOptions.settle_timeout_s must be a finite number > 0; got -5"),
        (dict(measure_timeout_s=math.nan), "ControllerOptions.measure_timeout_s must be a finite number > 0; got nan"),
        (dict(poll_interval_s=-1e-3), "ControllerOptions.poll_interval_s must be a finite number >= 0; got -0.001"),
    ],
)
def test_bad_controller_options_are_refused_by_name(kwargs, message):
    with pytest.raises(InputError) as err:
        ControllerOptions(**kwargs)
    assert str(err.value) == message


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(settle_time_s=-0.1), "SimulatorOptions.settle_time_s must be finite and within 0..inf; got -0.1"),
        (dict(measure_period_s="fast"), "SimulatorOptions.measure_period_s must be a number; got 'fast'"),
        (dict(ldv_range=math.inf), "SimulatorOptions.ldv_range must be finite and within 0..inf; got inf"),
        (dict(signal_level=100.5), "SimulatorOptions.signal_level must be finite and within 0..100; got 100.5"),
        (dict(signal_level=False), "SimulatorOptions.signal_level must be a number; got False"),
        (
            dict(initial_counter=2**32),
            "SimulatorOptions.initial_counter must be an integer 0..4294967295 (uint32); got 4294967296",
        ),
        (
            dict(initial_counter=1.0),
            "SimulatorOptions.initial_counter must be an integer 0..4294967295 (uint32); got 1.0",
        ),
        (dict(seed=-2), "SimulatorOptions.seed must be an integer >= 0; got -2"),
    ],
)
def test_bad_simulator_options_are_refused_by_name(kwargs, message):
    with pytest.raises(InputError) as err:
        SimulatorOptions(**kwargs)
    assert str(err.value) == message


def test_simulator_options_keep_their_values():
    opt = SimulatorOptions(settle_time_s=0, measure_period_s=0.001, initial_counter=np.uint32(2**32 - 1), seed=4)
    assert (opt.settle_time_s, opt.measure_period_s, opt.initial_counter, opt.seed) == (0.0, 0.001, 2**32 - 1, 4)
    assert type(opt.initial_counter) is int


def test_the_controller_takes_options_only_as_controller_options():
    pytest.importorskip("pymodbus")
    from sldv_core.modbus import ControllerSimulator, ModbusTransport, ScannerController

    with pytest.raises(InputError, match=r"^options must be a ControllerOptions; got dict$"):
        ScannerController("127.0.0.1", 1, options={"timeout_s": 0.1})
    with pytest.raises(InputError, match=r"^options must be a ControllerOptions; got SimulatorOptions$"):
        ModbusTransport("127.0.0.1", 1, options=SimulatorOptions())
    with pytest.raises(InputError, match=r"^options must be a SimulatorOptions; got ControllerOptions$"):
        ControllerSimulator(options=ControllerOptions())
    with pytest.raises(TypeError, match="unexpected keyword argument 'timeout_s'"):
        ScannerController("127.0.0.1", 1, timeout_s=0.1)
    ctl = ScannerController("127.0.0.1", 1, options=ControllerOptions(timeout_s=0.25, retries=0))
    assert (ctl.transport.timeout_s, ctl.transport.retries) == (0.25, 0)
