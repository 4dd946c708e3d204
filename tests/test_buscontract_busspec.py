"""Bus spec strings: the good forms and a clear ValueError for each malformed one."""

import dataclasses
import re

import pytest

from buscontract.busspec import DEFAULT_HUB_HOST, DEFAULT_HUB_PORT, BusSpec, parse_bus_spec

GOOD = {
    "lockstep": dict(kind="lockstep"),
    "lockstep?bitrate=500000": dict(kind="lockstep", bitrate=500_000),
    "hub": dict(kind="hub", channel="can0", host=DEFAULT_HUB_HOST, port=DEFAULT_HUB_PORT),
    "hub:127.0.0.1:29536": dict(kind="hub", channel="can0", host="127.0.0.1", port=29536),
    "hub:localhost:4000": dict(kind="hub", channel="can0", host="localhost", port=4000),
    "hub:[::1]:4000": dict(kind="hub", channel="can0", host="::1", port=4000),
    "hub/diag": dict(kind="hub", channel="diag", host=DEFAULT_HUB_HOST, port=DEFAULT_HUB_PORT),
    "hub?fd=1": dict(kind="hub", channel="can0", host=DEFAULT_HUB_HOST, port=DEFAULT_HUB_PORT, fd=True),
    "hub:127.0.0.1:4000/diag?fd=1&data_bitrate=2000000": dict(
        kind="hub", channel="diag", host="127.0.0.1", port=4000, fd=True, data_bitrate=2_000_000),
    "hub:[::1]:4000/tendril.main-2": dict(kind="hub", channel="tendril.main-2", host="::1", port=4000),
    "socketcan:can0": dict(kind="python-can", interface="socketcan", channel="can0"),
    "slcan:/dev/pts/3": dict(kind="python-can", interface="slcan", channel="/dev/pts/3"),
    "virtual:run42": dict(kind="python-can", interface="virtual", channel="run42"),
    "slcan:socket://127.0.0.1:5000?bitrate=1000000": dict(kind="python-can", interface="slcan",
                                                          channel="socket://127.0.0.1:5000", bitrate=1_000_000),
    "socketcan:can0?bitrate=500000&data_bitrate=2000000&fd=1": dict(
        kind="python-can", interface="socketcan", channel="can0", bitrate=500_000, data_bitrate=2_000_000, fd=True),
    "virtual:x?fd=0": dict(kind="python-can", interface="virtual", channel="x", fd=False),
}


@pytest.mark.parametrize("spec", sorted(GOOD))
def test_good_specs(spec):
    parsed = parse_bus_spec(spec)
    assert parsed == BusSpec(spec=spec, **GOOD[spec])


BAD = {
    "": "empty",
    "lockstep:x": "lockstep takes no channel",
    " lockstep": "whitespace",
    "hub:127.0.0.1": r"expected hub or hub:HOST:PORT",
    "hub:127.0.0.1:0": r"port=0 outside 1\.\.65535",
    "hub:127.0.0.1:http": r"port='http' is not a whole number",
    "hub:bad_host!:1": "bad host",
    "hub/": "bad hub channel ''",
    "hub/di<ag": "bad hub channel",
    "hub/-x": "bad hub channel",
    "hub:127.0.0.1/diag": r"expected hub or hub:HOST:PORT",
    "hub/diag?data_bitrate=2000000": "data_bitrate needs fd=1",
    "nosuchbus:can0": "unknown interface 'nosuchbus'",
    "socketcan": r"expected socketcan:CHANNEL",
    "socketcan:": r"expected socketcan:CHANNEL",
    "socketcan:can0?": r"nothing after '\?'",
    "socketcan:can0?bitrate": "is not key=value",
    "socketcan:can0?bitrate=fast": "is not a whole number",
    "socketcan:can0?bitrate=0": "outside",
    "socketcan:can0?bitrate=1&bitrate=2": "given twice",
    "socketcan:can0?speed=1": "unknown option 'speed'",
    "socketcan:can0?fd=maybe": "expected 0 or 1",
    "socketcan:can0?data_bitrate=2000000": "data_bitrate needs fd=1",
}


@pytest.mark.parametrize("spec", sorted(BAD))
def test_bad_specs_name_the_spec_and_the_reason(spec):
    with pytest.raises(ValueError, match=rf"^bus spec {re.escape(repr(spec))}: .*{BAD[spec]}") as caught:
        parse_bus_spec(spec)
    assert "\n" not in str(caught.value)


def test_specs_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        parse_bus_spec("lockstep").kind = "hub"


def test_python_can_kwargs():
    spec = parse_bus_spec("socketcan:can0?bitrate=500000&data_bitrate=2000000&fd=1")
    assert spec.python_can_kwargs() == {"interface": "socketcan", "channel": "can0", "bitrate": 500_000,
                                        "fd": True, "data_bitrate": 2_000_000}
    assert parse_bus_spec("virtual:run42").python_can_kwargs() == {"interface": "virtual", "channel": "run42"}
    with pytest.raises(ValueError, match="not a python-can bus"):
        parse_bus_spec("lockstep").python_can_kwargs()
