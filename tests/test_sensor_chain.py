"""Every sensor-chain kind changes the signal as specified and reproduces from its seed; a new fault leaves every
other stream alone; the Tendril's sensor file carries the MODELS.md defaults."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from harness.robot import find_robot
from harness.sensors.chain import ChannelSpec, SensorChain, SensorFault, SensorSpec, load_sensor_spec
from harness.sensors.kinds import SENSOR_KINDS, SensorSpecError

MS = 1_000_000


def spec(**settings) -> SensorSpec:
    return SensorSpec("test", {"x": ChannelSpec("x", "m", settings), "y": ChannelSpec("y", "m", {"noise": 0.1})},
                      "test")


def run(chain: SensorChain, signal, steps=20_000, step_ns=MS) -> np.ndarray:
    out = [0.0, 0.0]
    values = np.empty(steps)
    for n in range(steps):
        chain.sample(n * step_ns, [signal(n * step_ns * 1e-9), 0.0], out)
        values[n] = out[0]
    return values


def ramp(t):
    return 1e-3 * math.sin(2.3 * t) + 0.37e-4 * t


def test_quantisation_error_is_uniform_within_half_a_step():
    step = 25e-6
    chain = SensorChain(spec(resolution=step))
    truth = np.array([ramp(n * 1e-3) for n in range(20_000)])
    error = run(chain, ramp) - truth
    assert np.max(np.abs(error)) <= step / 2 + 1e-15
    assert np.std(error) == pytest.approx(step / math.sqrt(12), rel=0.03)
    histogram, _ = np.histogram(error, bins=10, range=(-step / 2, step / 2))
    assert histogram.min() > 0.8 * histogram.mean()


def test_resolution_loss_from_its_start():
    chain = SensorChain(spec(resolution=25e-6), [SensorFault("x", "resolution", {"step": 1e-4}, start=10.0)])
    values = run(chain, ramp)
    assert np.allclose(values[:10_000] / 25e-6, np.round(values[:10_000] / 25e-6), atol=1e-6)
    late = values[10_000:] / 1e-4
    assert np.allclose(late, np.round(late), atol=1e-6)
    assert not np.allclose(values[:10_000] / 1e-4, np.round(values[:10_000] / 1e-4), atol=1e-6)


def test_drift_ramp_slope_and_random_walk():
    chain = SensorChain(spec(), [SensorFault("x", "drift", {"rate": 2e-3}, start=5.0)])
    values = run(chain, lambda t: 0.0)
    assert np.all(values[:5000] == 0)
    slope = np.polyfit(np.arange(5000, 20000) * 1e-3, values[5000:], 1)[0]
    assert slope == pytest.approx(2e-3, rel=1e-9)
    walks = [run(SensorChain(spec(), [SensorFault("x", "drift", {"random_walk": 0.01})], seed=s),
                 lambda t: 0.0, steps=1000)[-1] for s in range(300)]
    assert np.std(walks) == pytest.approx(0.01 * math.sqrt(0.999), rel=0.15)  # sigma sqrt(t)


def test_white_noise_sigma_and_offset_and_range():
    noisy = run(SensorChain(spec(noise=0.05)), lambda t: 1.0)
    assert np.mean(noisy) == pytest.approx(1.0, abs=3 * 0.05 / math.sqrt(20_000))
    assert np.std(noisy) == pytest.approx(0.05, rel=0.03)
    shifted = run(SensorChain(spec(), [SensorFault("x", "offset", {"value": 0.2}, start=1.0, end=2.0)]),
                  lambda t: 1.0, steps=3000)
    assert set(shifted[:1000]) == {1.0} and set(np.round(shifted[1000:2000], 12)) == {1.2}
    assert set(shifted[2000:]) == {1.0}
    clipped = run(SensorChain(spec(range=[-1.0, 1.0])), lambda t: 3 * math.sin(t), steps=8000)
    assert clipped.max() == 1.0 and clipped.min() == -1.0


def test_spikes_stuck_dropout_and_delay():
    spiky = run(SensorChain(spec(), [SensorFault("x", "spikes", {"probability": 0.01, "amplitude": 5.0})]),
                lambda t: 0.0)
    assert set(np.abs(spiky)) == {0.0, 5.0} and abs(np.count_nonzero(spiky) - 200) < 3 * math.sqrt(200)
    stuck = run(SensorChain(spec(), [SensorFault("x", "stuck_at", {}, start=1.0, end=2.0)]), lambda t: t,
                steps=3000)
    assert np.all(stuck[1000:2000] == stuck[1000]) and stuck[2500] == pytest.approx(2.5)
    fixed = run(SensorChain(spec(), [SensorFault("x", "stuck_at", {"value": 7.0})]), lambda t: t, steps=10)
    assert set(fixed) == {7.0}
    dropped = run(SensorChain(spec(), [SensorFault("x", "dropout", {}, start=0.5, end=0.6)]), lambda t: t,
                  steps=1000)
    assert np.all(np.isnan(dropped[500:600])) and not np.any(np.isnan(dropped[:500]))
    delayed = run(SensorChain(spec(), [SensorFault("x", "delay", {"samples": 3})]), lambda t: t, steps=100)
    assert delayed[50] == pytest.approx(0.047)


def test_nonlinearity_peaks_at_the_stated_fraction():
    chain = SensorChain(spec(nonlinearity=0.025, full_scale=4.5))
    x = np.linspace(-4.5, 4.5, 2001)
    values = run(chain, lambda t: x[round(t * 1000)], steps=2001)
    error = values - x
    assert np.max(np.abs(error)) == pytest.approx(0.025 * 4.5, rel=1e-3)
    assert abs(x[np.argmax(error)]) == pytest.approx(4.5 / math.sqrt(3), abs=0.01)


def test_every_kind_reproduces_from_its_seed_and_streams_are_independent():
    faults = [SensorFault("x", kind, params) for kind, params in (
        ("spikes", {"probability": 0.1, "amplitude": 1.0}), ("drift", {"random_walk": 0.1}),
        ("dropout", {"probability": 0.1}), ("noise", {"sigma": 0.1}))]
    a = run(SensorChain(spec(noise=0.1), faults, seed=3), ramp, steps=500)
    b = run(SensorChain(spec(noise=0.1), faults, seed=3), ramp, steps=500)
    c = run(SensorChain(spec(noise=0.1), faults, seed=4), ramp, steps=500)
    assert np.array_equal(a, b, equal_nan=True) and not np.array_equal(a, c, equal_nan=True)
    # adding a fault on x leaves channel y's noise stream untouched
    def y_values(chain):
        out, values = [0.0, 0.0], []
        for n in range(300):
            chain.sample(n * MS, [0.0, 0.0], out)
            values.append(out[1])
        return values
    assert y_values(SensorChain(spec(), [], seed=9)) == y_values(SensorChain(spec(), faults, seed=9))


def test_registry_and_errors():
    assert set(SENSOR_KINDS) >= {"range", "nonlinearity", "resolution", "offset", "drift", "noise", "spikes",
                                 "stuck_at", "dropout", "delay"}
    with pytest.raises(SensorSpecError, match="x: spikes: needs amplitude"):
        SensorChain(spec(), [SensorFault("x", "spikes", {"probability": 0.1})])
    with pytest.raises(SensorSpecError, match="not a measured channel"):
        SensorChain(spec(), [SensorFault("z", "offset", {"value": 1.0})])
    with pytest.raises(SensorSpecError, match="step = -1"):
        SensorChain(spec(), [SensorFault("x", "resolution", {"step": -1.0})])


def test_tendril_sensor_file_has_the_models_defaults():
    tendril = find_robot("tendril").sensor_spec()
    for i in (1, 2, 3):
        assert tendril.channels[f"dL_{i}"].settings["resolution"] == 25e-6
        assert tendril.channels[f"T_{i}"].settings["noise"] == 0.05


def test_a_group_stands_for_like_channels_each_with_its_own_noise(tmp_path):
    path = tmp_path / "skin.toml"
    path.write_text('robot = "x"\n[channel.tau_1]\nunit = "N.m"\nnoise = 0.01\n'
                    '[group.taxels]\nchannels = "taxel_{}"\nindices = [1, 60]\nunit = "N"\nnoise = 0.02\n'
                    'range = [0.0, 10.0]\nresolution = 0.0392\n')
    loaded = load_sensor_spec("x", path)
    assert list(loaded.channels) == ["tau_1"] + [f"taxel_{k}" for k in range(1, 61)]
    assert all(loaded.channels[f"taxel_{k}"].settings == {"unit": "N", "noise": 0.02, "range": [0.0, 10.0],
                                                          "resolution": 0.0392} for k in range(1, 61))
    assert loaded.channels["taxel_7"].source == "taxel_7"
    chain = SensorChain(loaded, seed=4)
    out = [0.0] * 61
    samples = []
    for n in range(200):
        chain.sample(n * 1_000_000, [0.0] + [5.0] * 60, out)
        samples.append(list(out[1:]))
    samples = np.array(samples)
    assert np.all(np.abs(samples - 5.0) < 0.2)
    assert not np.array_equal(samples[:, 0], samples[:, 1])          # each channel its own stream


@pytest.mark.parametrize("group, message", [
    ('channels = "taxel"\nindices = [1, 3]', "one {} for the index"),
    ('channels = "taxel_{}"\nindices = [3, 1]', "indices must be [first, last]"),
    ('channels = "taxel_{}"\nindices = [1]', "indices must be [first, last]"),
    ('channels = "tau_{}"\nindices = [1, 2]', "tau_1 is also a channel of its own"),
    ('channels = "taxel_{}"\nindices = [1, 2]\ngain = 3.0', "group.g: unknown key(s) gain"),
])
def test_a_bad_group_names_the_file_and_the_group(tmp_path, group, message):
    path = tmp_path / "skin.toml"
    path.write_text(f'robot = "x"\n[channel.tau_1]\nunit = "N.m"\n[group.g]\n{group}\n')
    with pytest.raises(SensorSpecError, match=re.escape(message)) as error:
        load_sensor_spec("x", path)
    assert str(error.value).startswith(str(path))


def test_the_arm_sensor_file_has_paper_2s_torque_sensors_and_an_8_bit_skin():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "fixtures" / "sensors" / "arm.toml"
    arm = load_sensor_spec("arm", path)
    assert len(arm.channels) == 4 + 4 + 60
    for i, (full_scale, lsb) in enumerate(zip((12.5, 10.5, 4.5, 4.5), (10.77e-3, 9.02e-3, 4.31e-3, 4.31e-3)), 1):
        settings = arm.channels[f"tau_J_{i}"].settings
        assert settings["range"] == [-full_scale, full_scale] and settings["resolution"] == lsb
        assert settings["noise"] == pytest.approx(lsb / 2) and settings["nonlinearity"] == 0.025
        assert settings["full_scale"] == full_scale
        assert arm.channels[f"theta_{i}"].settings["resolution"] == pytest.approx(2 * math.pi / 2 ** 17)
    taxel = arm.channels["taxel_60"].settings
    assert taxel["range"][1] / taxel["resolution"] == pytest.approx(255.0)       # 8 bits
