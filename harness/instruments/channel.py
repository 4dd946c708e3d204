"""Instrument channels of a run: a plan's `[[instrument]]` entries, one registered kind each (a force gauge so far),
read beside the bus and recorded with their own timestamps. In lockstep a reading is asked for at its virtual
sample time and waited for (deterministic); in real time the instrument streams at its rate and each step takes,
without waiting, what has arrived, so a slow serial line never holds up a step. Readings are stamped in the run's
virtual time, as the truth they are scored against."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Sequence

import numpy as np

from harness.registry import registrar

INSTRUMENT_KINDS: dict[str, type["Instrument"]] = {}
register_instrument = registrar(INSTRUMENT_KINDS)
NS_PER_S = 1_000_000_000
EMULATED = "emulated"


class InstrumentError(RuntimeError):
    """An instrument that cannot be opened or stopped answering; the message names it and its port."""


@dataclass
class Readings:
    """What an instrument reported: times [s, virtual time] and values (in its quantity's SI unit)."""

    times: list[float] = field(default_factory=list)
    values: list[float] = field(default_factory=list)

    def add(self, t_s: float, value: float) -> None:
        self.times.append(t_s)
        self.values.append(value)


class Instrument:
    """One instrument: `step(t_ns, outputs)` each step (the plant's outputs at t_n, for an emulated one), `start()`
    when a real-time run starts pacing, `close()`; `readings` collects what it reported."""

    kind: ClassVar[str] = ""
    quantity: ClassVar[str] = ""            # what `readings.values` hold, e.g. "N"

    def __init__(self, name: str, rate: float):
        self.name = name
        self.rate = rate
        self.period_ns = round(NS_PER_S / rate)
        self.readings = Readings()
        self._next_ns = 0
        self._streaming = False

    def step(self, t_ns: int, outputs: Sequence[float]) -> None:
        self.emulate(t_ns, outputs)
        if self._streaming:
            # what arrived since the last step, stamped back from this step's time at the instrument's period (a
            # USB adapter delivers a burst at once)
            values = self.poll()
            for k, value in enumerate(values):
                self.readings.add(max(0, t_ns - (len(values) - 1 - k) * self.period_ns) / NS_PER_S, value)
        elif t_ns >= self._next_ns:
            self._next_ns += self.period_ns * max(1, (t_ns - self._next_ns) // self.period_ns + 1)
            self.readings.add(t_ns / NS_PER_S, self.read())

    def start(self) -> None:
        """Real time from now: the instrument streams at its rate and each step takes what has arrived. No thread:
        one would fight the paced loop for the interpreter."""
        self._streaming = True
        self.begin_stream()

    def close(self) -> None:
        """Release the instrument (its port, an emulator)."""

    @classmethod
    def from_entry(cls, entry, robot, output_index: dict[str, int], seed: int) -> "Instrument":
        """The instrument a plan's `[[instrument]]` entry describes, on `robot`'s plant (outputs by name)."""
        raise NotImplementedError

    def emulate(self, t_ns: int, outputs: Sequence[float]) -> None:
        """Advance an emulated instrument to the plant's state at t_n (a real one measures the real world)."""

    def read(self) -> float:
        """One reading, asked for and waited for (lockstep: a deterministic value at the step)."""
        raise NotImplementedError

    def begin_stream(self) -> None:
        """Have the instrument report by itself at its rate (real time)."""
        raise NotImplementedError

    def poll(self) -> list[float]:
        """Every reading that has arrived, without waiting (real time)."""
        raise NotImplementedError


@register_instrument("force_gauge")
class ForceGaugeInstrument(Instrument):
    """A force gauge on a serial port (harness.instruments.gauge_driver). `port = "emulated"` puts the rig's own
    gauge (harness.instruments.gauge_emulator: its sensor model reading the magnitude of the plant's truth contact
    force at `site`) on a pseudo-terminal and reads it through the same driver as a real one."""

    kind = "force_gauge"
    quantity = "N"

    def __init__(self, name: str, rate: float, port: str, force_sources: Sequence[int] | None, model=None,
                 baudrate: int = 115200):
        super().__init__(name, rate)
        from harness.instruments.gauge_driver import ForceGauge, GaugeError

        self._error = GaugeError
        self.emulator = None
        self.force_sources = tuple(force_sources or ())
        if port == EMULATED:
            from harness.instruments.gauge_emulator import GaugeEmulator

            self.emulator = GaugeEmulator(model, baudrate)
            port = self.emulator.port
        self.port = port
        self.gauge = None
        try:
            self.gauge = ForceGauge(port, baudrate=baudrate)
            self.gauge.stop_stream()          # a gauge an earlier run left streaming answers queries again
            self.gauge.set_unit("N")
        except (self._error, OSError, ValueError) as error:
            if self.gauge is not None:
                self.gauge.close()
            self._close_emulator()
            raise InstrumentError(f"instrument {name}: {port}: {error}") from None

    @classmethod
    def from_entry(cls, entry, robot, output_index: dict[str, int], seed: int) -> "ForceGaugeInstrument":
        from harness.instruments.gauge_model import GaugeModel

        site = robot.site_index(entry.site or robot.default_site)
        sources = [output_index[f"site_{site}_force_{axis}"] for axis in "xyz"]
        model = GaugeModel(entry.resolution, entry.noise, entry.lag, entry.range, seed, f"instrument:{entry.name}")
        return cls(entry.name, entry.rate, entry.port, sources, model, entry.baudrate)

    def emulate(self, t_ns: int, outputs: Sequence[float]) -> None:
        if self.emulator is not None:
            force = float(np.linalg.norm([outputs[i] for i in self.force_sources]))
            self.emulator.update(t_ns, force)

    def read(self) -> float:
        try:
            return self.gauge.read().newtons
        except self._error as error:
            raise InstrumentError(f"instrument {self.name}: {error}") from None

    def begin_stream(self) -> None:
        try:
            self.gauge.start_stream(self.rate)
        except self._error as error:
            raise InstrumentError(f"instrument {self.name}: {error}") from None

    def poll(self) -> list[float]:
        try:
            return [reading.newtons for reading in self.gauge.stream_readings()]
        except self._error as error:
            raise InstrumentError(f"instrument {self.name}: {error}") from None

    def close(self) -> None:
        try:
            if self.gauge.streaming:
                self.gauge.stop_stream()
        except (self._error, OSError):
            pass                       # a gauge that went away: closing is all that is left to do
        finally:
            self.gauge.close()
            self._close_emulator()

    def _close_emulator(self) -> None:
        if self.emulator is not None:
            self.emulator.close()


def build_instruments(entries: Sequence, robot, output_index: dict[str, int], seed: int) -> list[Instrument]:
    """Every instrument of a plan, opened; if one cannot be, those already open are closed first."""
    built: list[Instrument] = []
    try:
        for entry in entries:
            built.append(INSTRUMENT_KINDS[entry.kind].from_entry(entry, robot, output_index, seed))
    except BaseException:
        for instrument in built:
            instrument.close()
        raise
    return built


def trace_columns(instruments: Sequence[Instrument], rows: int, step_ns: int) -> dict[str, np.ndarray]:
    """Each instrument's readings as two trace columns, `instrument.<name>` and `instrument.<name>_time` (its own
    timestamp [s]), on the row of the step it was taken in; NaN where it took none."""
    out = {}
    for instrument in instruments:
        values, times = np.full(rows, np.nan), np.full(rows, np.nan)
        for t_s, value in zip(instrument.readings.times, instrument.readings.values):
            row = min(rows - 1, int(round(t_s * NS_PER_S)) // step_ns)
            values[row], times[row] = value, t_s
        out[f"instrument.{instrument.name}"] = values
        out[f"instrument.{instrument.name}_time"] = times
    return out
