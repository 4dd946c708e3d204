"""The force gauge: its sensor model against independent expectations, and the emulator and the pyserial driver
talking over a real pseudo-terminal (protocol, units, peak, errors, streaming in virtual time, prompt close)."""
from __future__ import annotations

import math
import os
import select
import statistics
import threading
import time
import tty

import pytest

from harness.instruments.gauge_driver import ForceGauge, GaugeError, GaugeReading
from harness.instruments.gauge_emulator import GaugeEmulator
from harness.instruments.gauge_model import GaugeModel

MS = 1_000_000                                   # ns
NEWTONS_PER = {"N": 1.0, "kgf": 9.80665, "gf": 0.00980665, "lbf": 0.45359237 * 9.80665,
               "ozf": 0.45359237 * 9.80665 / 16}  # from the definitions, not from the code under test


def ideal(**overrides) -> GaugeModel:
    """A gauge without noise or lag, so readings are exact expectations."""
    return GaugeModel(**{"noise": 0.0, "lag": 0.0, **overrides})


def readings(model: GaugeModel, forces) -> list[float]:
    out = []
    start = model.t_ns
    for n, force in enumerate(forces, start=1):           # one update a millisecond from where the model is
        model.update(start + n * MS, force)
        out.append(model.reading)
    return out


# --- the model ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("steps", [1, 5, 50])
def test_a_step_through_the_lag_reaches_one_minus_1_over_e_at_one_time_constant(steps):
    model = GaugeModel(noise=0.0, lag=0.005, resolution=0.001)
    for k in range(1, steps + 1):                # exact integration: the step size does not matter
        model.update(k * 5 * MS // steps, 1.0)
    assert model.reading == pytest.approx(1.0 - math.exp(-1.0), abs=0.0005 + 1e-12)


def test_readings_are_whole_multiples_of_the_resolution_within_half_of_one():
    model = ideal(resolution=0.01)
    forces = [0.0, 0.004, 0.006, 0.123, -0.987, 3.14159, -0.0049]
    for force, reading in zip(forces, readings(model, forces)):
        assert abs(reading / 0.01 - round(reading / 0.01)) < 1e-9
        assert abs(reading - force) <= 0.005 + 1e-12
    assert readings(ideal(resolution=0.5), [0.75, 1.25]) == [1.0, 1.0]      # half-even, as Python rounds


def test_readings_saturate_at_full_scale():
    assert readings(ideal(range=50.0), [80.0, -1e6, 49.5]) == [50.0, -50.0, 49.5]


def test_tare_makes_the_present_force_zero():
    model = ideal()
    model.update(MS, 2.0)
    model.tare()
    assert model.reading == 0.0                  # at once, not at the next update
    assert readings(model, [3.0])[0] == pytest.approx(1.0)


def test_the_peak_keeps_the_largest_magnitude_with_its_sign_until_reset():
    model = ideal()
    readings(model, [1.0, 3.0, -5.0, 2.0])
    assert model.peak == -5.0
    model.reset_peak()
    assert model.peak == 2.0
    readings(model, [1.5])
    assert model.peak == 2.0


def test_noise_is_reproducible_by_seed_and_name_and_independent_otherwise():
    forces = [0.5] * 200
    first = readings(GaugeModel(seed=3, name="tip"), forces)
    assert readings(GaugeModel(seed=3, name="tip"), forces) == first
    assert readings(GaugeModel(seed=3, name="base"), forces) != first
    assert readings(GaugeModel(seed=4, name="tip"), forces) != first


def test_the_noise_has_the_declared_standard_deviation():
    n, sigma = 4000, 0.01
    samples = readings(GaugeModel(noise=sigma, lag=0.0, resolution=1e-6, seed=11), [0.0] * n)
    # The sample std dev of n Gaussian draws has a relative spread of 1/sqrt(2n) (1.1 % here): 5 % is > 4 sigma.
    assert statistics.stdev(samples) == pytest.approx(sigma, rel=0.05)
    assert abs(statistics.fmean(samples)) < 4 * sigma / math.sqrt(n)


@pytest.mark.parametrize("arguments, parameter", [
    ({"resolution": 0.0}, "resolution"), ({"noise": -0.1}, "noise"), ({"lag": math.inf}, "lag"),
    ({"range": math.nan}, "range"), ({"resolution": "1"}, "resolution"), ({"seed": 1.5}, "seed"),
])
def test_a_bad_parameter_is_refused_by_name(arguments, parameter):
    with pytest.raises(ValueError, match=parameter):
        GaugeModel(**arguments)


def test_time_does_not_run_backwards():
    model = ideal()
    model.update(2 * MS, 1.0)
    with pytest.raises(ValueError, match="t_ns"):
        model.update(MS, 1.0)


# --- the emulator and the driver over a pty -----------------------------------------------------------------------
@pytest.fixture
def rig():
    with GaugeEmulator(ideal()) as emulator, ForceGauge(emulator.port, timeout=2.0) as gauge:
        yield emulator, gauge


def test_a_query_answers_the_reading_as_of_the_last_update(rig):
    emulator, gauge = rig
    assert gauge.read() == GaugeReading(0.0, "N", 0.0)
    emulator.update(MS, 1.2344)
    assert gauge.read() == GaugeReading(1.234, "N", 1.234)
    emulator.update(2 * MS, -0.5)
    assert gauge.query("?") == "-0.500 N"


def test_commands_end_with_cr_lf_or_crlf_in_any_case_and_replies_with_crlf():
    with GaugeEmulator(ideal()) as emulator:
        emulator.update(MS, 0.326)
        client = os.open(emulator.port, os.O_RDWR | os.O_NOCTTY)
        try:
            tty.setraw(client)
            os.write(client, b"?\rkgf\nu?\r\n\r\nn\r")          # an empty line has no reply
            assert raw_lines(client, 4) == b"0.326 N\r\nOK\r\nkgf\r\nOK\r\n"
            os.write(client, b"\xff\x01Q\r")                        # line noise: an error, printable
            assert raw_lines(client, 1) == b"E unknown command '??Q'\r\n"
            os.write(client, b"B" * 100)                         # no terminator yet: refused at once
            assert raw_lines(client, 1) == b"E line too long (more than 64 characters)\r\n"
            os.write(client, b"B" * 1000 + b"?\r?\r")          # discarded up to its end, then answered
            assert raw_lines(client, 1) == b"0.326 N\r\n"
        finally:
            os.close(client)


def raw_lines(fd: int, count: int) -> bytes:
    out = b""
    deadline = time.monotonic() + 5.0
    while out.count(b"\r\n") < count and time.monotonic() < deadline:
        if select.select([fd], [], [], max(0.0, deadline - time.monotonic()))[0]:
            out += os.read(fd, 4096)
    return out


def test_zero_tares_the_gauge(rig):
    emulator, gauge = rig
    emulator.update(MS, 2.0)
    gauge.zero()
    assert gauge.read().newtons == 0.0
    emulator.update(2 * MS, 2.5)
    assert gauge.read().newtons == pytest.approx(0.5)


@pytest.mark.parametrize("unit, shown", [("N", "10.000 N"), ("kgf", "1.0197 kgf"), ("GF", "1019.7 gf"),
                                         ("lbf", "2.2481 lbf"), ("ozf", "35.969 ozf")])
def test_each_unit_converts_with_decimals_that_show_the_resolution(rig, unit, shown):
    emulator, gauge = rig
    emulator.update(MS, 10.0)
    gauge.set_unit(unit)
    assert gauge.unit() == shown.split()[1]
    assert gauge.query("?") == shown
    reading = gauge.read()
    half_digit = 0.5 * 10.0 ** -len(shown.split()[0].partition(".")[2])
    assert abs(reading.value - 10.0 / NEWTONS_PER[reading.unit]) <= half_digit
    assert abs(reading.newtons - 10.0) <= half_digit * NEWTONS_PER[reading.unit] + 1e-12


def test_the_peak_and_its_reset(rig):
    emulator, gauge = rig
    for n, force in enumerate([1.0, 4.0, -2.0], start=1):
        emulator.update(n * MS, force)
    assert gauge.peak().value == 4.0
    gauge.reset_peak()
    assert gauge.peak().value == -2.0


def test_identify_names_model_serial_and_firmware(rig):
    _, gauge = rig
    assert gauge.identify().split()[::2] == ["HIL-RIG", "SN", "FW"]


def test_an_error_reply_raises_naming_port_and_command(rig):
    emulator, gauge = rig
    with pytest.raises(GaugeError) as caught:
        gauge.query("xyz")
    message = str(caught.value)
    assert emulator.port in message and "'xyz'" in message and "unknown command" in message
    assert "\n" not in message
    with pytest.raises(GaugeError, match="STREAM"):
        gauge.query("STREAM 5000")
    assert gauge.read().unit == "N"              # the gauge goes on answering


def test_an_overlong_line_is_refused_once_and_discarded(rig):
    emulator, gauge = rig
    with pytest.raises(GaugeError, match="too long"):
        gauge.query("A" * 300)
    emulator.update(MS, 0.25)
    assert gauge.read().value == 0.25            # no second error, nothing of the long line left over


def test_streaming_runs_in_virtual_time(rig):
    emulator, gauge = rig
    gauge.start_stream(50)
    with pytest.raises(GaugeError, match="streaming"):
        gauge.read()
    for n in range(1, 101):                      # 100 ms of virtual time, updated every 1 ms
        emulator.update(n * MS, n * 0.01)
    lines: list[GaugeReading] = []
    deadline = time.monotonic() + 5.0
    while len(lines) < 5 and time.monotonic() < deadline:
        lines += gauge.stream_readings()
    gauge.stop_stream()
    lines += gauge.stream_readings()
    assert [r.value for r in lines] == [0.2, 0.4, 0.6, 0.8, 1.0]      # at 20, 40, … 100 ms, no more
    assert gauge.read().value == 1.0             # after STOP a reply is a reply


@pytest.mark.parametrize("client_reads_at", [0, 7, 33])
def test_the_stream_is_the_models_readings_at_whole_periods_whenever_the_client_reads(client_reads_at):
    reference = GaugeModel(seed=5)
    expected = [f"{r:.3f}" for n, r in enumerate(readings(reference, [1.0] * 50), start=1) if n % 5 == 0]
    with GaugeEmulator(GaugeModel(seed=5)) as emulator, ForceGauge(emulator.port) as gauge:
        gauge.start_stream(200)
        lines: list[GaugeReading] = []
        for n in range(1, 51):                   # 50 ms at 200 Hz: a line at 5, 10, … 50 ms
            emulator.update(n * MS, 1.0)
            if n == client_reads_at:
                lines += gauge.stream_readings()
        gauge.stop_stream()                      # every line before its OK is kept
        lines += gauge.stream_readings()
    assert [f"{r.value:.3f}" for r in lines] == expected


def test_no_reply_within_the_timeout_raises():
    master, slave = os.openpty()                 # a terminal with nothing behind it
    try:
        tty.setraw(slave)
        with ForceGauge(os.ttyname(slave), timeout=0.2) as gauge:
            with pytest.raises(GaugeError, match=r"'\?'.*no reply within 0.2 s"):
                gauge.read()
    finally:
        os.close(master)
        os.close(slave)


def test_an_unparseable_reply_raises():
    with ForceGauge("loop://", timeout=0.5) as gauge:                # a loopback echoes the command back
        with pytest.raises(GaugeError, match=r"loop://: '\?P': unparseable reply '\?P'"):
            gauge.peak()


def test_close_is_prompt_and_stops_the_server():
    emulator = GaugeEmulator(ideal())
    with ForceGauge(emulator.port) as gauge:
        gauge.read()
    started = time.monotonic()
    emulator.close()
    assert time.monotonic() - started < 0.5
    assert not [t for t in threading.enumerate() if t.name == f"gauge emulator {emulator.port}"]
