"""A plan's force gauge through the rig: the emulated gauge on its pseudo-terminal, read through the pyserial driver,
lands in the traces with its timestamps, reproducibly in lockstep and streamed in real time; its tap forces match
the plant's truth impulse; the DIM is compared with it as paper 1 §IV-E compared it with a load cell; bad
instrument entries are plan errors and a gauge that is not there ends the run with a reason."""
from __future__ import annotations

import numpy as np
import pytest

from harness.instruments.gauge_metrics import tap_forces
from harness.plan.loader import PlanError, load_plan_data
from harness.runner import Run, RunOptions
from harness.scoring import Episode

NODE = {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"}
TAP = {"t": 0.5, "duration": 0.02, "peak_force": 0.8, "direction": [1.0, 0.0, 0.0]}


def plan(extra: dict, duration: float = 1.2, mode: str = "lockstep"):
    data = {"plan": {"name": "gauged", "plant": "tendril", "duration": duration, "seed": 3, "mode": mode},
            "operator": {"goal": "hold", "theta": [0.0, 0.0]}, "impact": [TAP], "dut": NODE, **extra}
    return load_plan_data(data, "inline.toml")


def run(extra: dict, **kwargs):
    from harness.result import build_result

    loaded = plan(extra, **kwargs)
    record = Run(loaded, RunOptions()).execute()
    return record, build_result(loaded, RunOptions(), record)


def test_tap_forces_integrate_the_readings_over_the_tap_and_its_window():
    times = np.arange(0.0, 1.0, 0.001)
    values = np.where((times >= 0.5) & (times < 0.52), 0.4, 0.0)      # a 20 ms, 0.4 N rectangle
    (force,) = tap_forces(times, values, [Episode(0.5, 0.52)], window=0.1, period=0.001)
    assert force == pytest.approx(0.4, rel=0.06)                        # 21 samples of 20 ms: one sample's edge


def test_an_emulated_gauge_is_recorded_each_sample_and_measures_the_taps_impulse():
    record, result = run({"instrument": [{"kind": "force_gauge", "rate": 1000.0}]})
    assert record.verdict_error is None
    values, times = record.traces["instrument.gauge"], record.traces["instrument.gauge_time"]
    assert np.count_nonzero(~np.isnan(values)) == 1200
    np.testing.assert_array_equal(times[:1200], record.traces["time"][:1200])     # lockstep: stamped at the step
    measured = {m.name: m.value for m in result.measurements}
    truth = next(e for e in result.events if e["detector"] == "dim")["force_true"]
    assert measured["gauge.taps"] == 1 and measured["gauge.tap_force_mean"] == pytest.approx(truth, rel=0.03)
    estimate = next(e for e in result.events if e["detector"] == "dim")["force_est"]
    assert measured["dim.gauge_error"] == pytest.approx(abs(estimate - measured["gauge.tap_force_mean"]))
    again, _ = run({"instrument": [{"kind": "force_gauge", "rate": 1000.0}]})
    np.testing.assert_array_equal(values, again.traces["instrument.gauge"])        # same plan and seed, same reads


def test_in_real_time_the_gauge_streams_and_each_reading_keeps_its_own_time():
    record, result = run({"instrument": [{"kind": "force_gauge", "rate": 200.0}]}, duration=1.0, mode="realtime")
    assert record.verdict_error is None
    taken = ~np.isnan(record.traces["instrument.gauge"])
    assert 180 <= np.count_nonzero(taken) <= 201                # 200 Hz for 1 s, the last maybe still in flight
    stamps = record.traces["instrument.gauge_time"][taken]
    assert np.all(np.diff(stamps) > 0) and stamps[-1] <= 1.1
    assert {m.name: m.value for m in result.measurements}["gauge.taps"] == 1


@pytest.mark.parametrize("entry, key", [
    ({"kind": "thermometer"}, "instrument[0].kind"),
    ({"kind": "force_gauge", "site": "elbow"}, "instrument[0].site"),
    ({"kind": "force_gauge", "rate": 2000.0}, "instrument[0].rate"),
])
def test_a_bad_instrument_entry_is_a_plan_error_naming_its_key(entry, key):
    with pytest.raises(PlanError, match=key.replace("[", r"\[").replace("]", r"\]")):
        plan({"instrument": [entry]})


def test_two_gauges_are_refused():
    with pytest.raises(PlanError, match="one force gauge a plan"):
        plan({"instrument": [{"kind": "force_gauge"}, {"kind": "force_gauge", "name": "second"}]})


def test_a_gauge_that_is_not_there_ends_the_run_naming_its_port():
    record = Run(plan({"instrument": [{"kind": "force_gauge", "port": "/dev/ttyUSB97"}]}), RunOptions()).execute()
    assert record.verdict_error is not None and "/dev/ttyUSB97" in record.verdict_error
