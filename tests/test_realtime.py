"""Real-time runs: the pacer keeps absolute deadlines and records each step's lateness; the SYNC → command latency
is read off stamped frames; the safety functions act in real time as in lockstep (e-stop, watchdog, interlock);
and an acceptance run against a DUT in its own process on the hub writes an evidence pack that verifies. Timing
figures are checked for presence and sense only, never against a wall-clock limit (machines differ 3×)."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import can
import numpy as np
import pytest

from buscontract.sync import Heartbeat, SyncConvention
from harness.answer_latency import AnswerLatency
from harness.plan.loader import load_plan_data
from harness.realtime import SPIN_NS, Pacer, lateness_summary
from harness.runner import Run, RunOptions

ROOT = Path(__file__).resolve().parents[1]
NODE = {"node": "contact.continuum:ContinuumNode", "preset": "tuned-moving"}
CIRCLE = {"goal": "circumnutation", "bend": 0.6, "period": 4.0}
MS = 1_000_000


class FakeClock:
    """A monotonic clock that moves only when the pacer idles (by what it asked) or spins (a µs a look)."""

    def __init__(self):
        self.now = 5 * MS
        self.idled: list[float] = []

    def __call__(self) -> int:
        self.now += 1_000
        return self.now

    def idle(self, seconds: float) -> None:
        self.idled.append(seconds)
        self.now += round(seconds * 1e9)


def test_the_pacer_waits_for_each_absolute_deadline_and_records_how_late_each_step_began():
    clock = FakeClock()
    pacer = Pacer(MS, 4, idle=clock.idle, clock=clock)
    pacer.start()
    for n in range(4):
        pacer.wait(n)
        if n == 1:
            clock.now += 1_500_000              # step 1 overran: step 2 starts late, step 3 on its deadline again
    lateness = pacer.lateness_ns
    assert lateness[0] <= 2_000 and lateness[1] <= 2_000 and lateness[3] <= 2_000
    assert 500_000 <= lateness[2] <= 510_000  # due at start + 2 ms, began at start + 1 ms + 1.5 ms
    assert all(seconds * 1e9 >= 0 for seconds in clock.idled)
    assert clock.idled and all(seconds * 1e9 <= MS for seconds in clock.idled)      # never past SPIN_NS early
    assert SPIN_NS < MS


def test_after_a_stall_the_pacer_drops_the_lost_deadlines_instead_of_bursting():
    clock = FakeClock()
    pacer = Pacer(MS, 6, idle=clock.idle, clock=clock)
    pacer.start()
    pacer.wait(0)
    clock.now += 10_500_000                   # step 0 took 10.5 ms
    starts = []
    for n in range(1, 6):
        pacer.wait(n)
        starts.append(clock.now)
    assert pacer.dropped_deadlines == 9 and pacer.lateness_ns[1] > 9 * MS
    # step 2 waits for the next deadline on the old grid, and from there the steps come at the rate again
    assert all(later - earlier >= MS - 2_000 for earlier, later in zip(starts[1:], starts[2:]))
    assert (starts[1] - pacer.start_ns) % MS <= 2_000


def test_the_pacer_tells_the_rigs_late_steps_from_the_hosts():
    """Late after the rig's work overran on the CPU: the rig's. Late out of the wait, or after work the host
    stretched (the wall time ran on, the thread's CPU time did not): the host's."""
    clock, cpu = FakeClock(), {"off": 0}          # the thread's CPU time: the wall time minus idling and theft

    def idle(seconds: float) -> None:
        clock.idle(seconds)
        cpu["off"] += round(seconds * 1e9) + (2_500_000 if pacer.steps == 3 else 0)
        clock.now += 2_500_000 if pacer.steps == 3 else 0          # the host wakes the wait for step 3 late

    pacer = Pacer(MS, 10, idle=idle, clock=clock, cpu_clock=lambda: clock.now - cpu["off"])
    pacer.start()
    for n in range(10):
        pacer.wait(n)
        work = {1: 3_200_000, 6: 3_400_000}.get(n, 300_000)         # steps 1 and 6 take over 3 ms of wall time
        clock.now += work
        cpu["off"] += 3_000_000 if n == 6 else 0                    # step 6's: 3 ms of it the CPU was elsewhere
    summary = pacer.summary()
    late = [n for n in range(10) if pacer.lateness_ns[n] > MS]
    assert late == [2, 3, 7] and summary["late_steps"] == 3
    assert summary["late_steps_rig"] == 1 and summary["late_steps_host"] == 2        # step 2; steps 3 and 7
    assert summary["step_work_max"] == pytest.approx(3.4e-3, abs=5e-6)
    assert summary["step_work_p50"] == pytest.approx(0.3e-3, abs=5e-6)


def test_the_lateness_summary_counts_steps_later_than_one_step():
    lateness = np.array([0, 1_000, 2_000, 3_000, 1_500_000, 40_000] * 100, dtype=np.int64)
    summary = lateness_summary(lateness, MS)
    assert summary["late_steps"] == 100 and summary["late_step_fraction"] == pytest.approx(1 / 6)
    assert summary["lateness_max"] == pytest.approx(1.5e-3)
    assert summary["lateness_p50"] == pytest.approx(np.percentile(lateness, 50) / 1e9)
    assert sum(summary["lateness_histogram_us"].values()) == len(lateness)
    assert summary["lateness_histogram_us"]["1000-2000"] == 100


def test_answer_latency_pairs_each_heartbeat_with_the_sync_it_echoes():
    convention = SyncConvention.for_robot("tendril")
    command_id = 0x100

    def frame(t, frame_id, data):
        return can.Message(timestamp=t, arbitration_id=frame_id, data=data, channel=1)

    meter = AnswerLatency(convention, [command_id])
    frames = []
    for n, delay in enumerate([0.0003, 0.0004, 0.0012]):       # the third answers after the next SYNC went out
        t = n * 0.001
        frames.append(frame(t, convention.sync.frame_id, convention.encode_sync(n, n * MS)))
        frames.append(frame(t + delay, command_id, bytes(8)))
        frames.append(frame(t + delay + 1e-5, convention.heartbeat.frame_id,
                            convention.encode_heartbeat(Heartbeat(n))))
    frames.sort(key=lambda m: m.timestamp)
    for message in frames:
        meter(message)
    assert meter.latencies == pytest.approx([0.0003, 0.0004, 0.0012])
    assert meter.summary()["sync_command_latency_p50"] == pytest.approx(0.0004)


# --- the safety functions, paced by the wall clock --------------------------------------------------------------

def realtime_run(extra: dict, duration: float = 1.5, goal=CIRCLE, out: Path | None = None):
    data = {"plan": {"name": "rt", "plant": "tendril", "duration": duration, "seed": 9, "mode": "realtime"},
            "operator": goal, "dut": NODE, **extra}
    loaded = load_plan_data(data, "inline.toml")
    run = Run(loaded, RunOptions(out_dir=str(out) if out else None))
    record = run.execute()
    assert record.verdict_error is None
    return record


def test_a_realtime_run_reports_its_pacing_and_the_settings_it_got(tmp_path):
    record = realtime_run({"safety": {"estop": [{"at": 0.5, "release": 1.0}]}}, out=tmp_path)
    timing = record.timing
    assert timing["mode"] == "realtime" and set(timing["realtime"]) >= {"sched_fifo", "affinity", "memory_locked"}
    for name in ("sched_fifo", "memory_locked"):     # each either held or says why the machine refused it
        assert bool(timing["realtime"][name]) != bool(timing["realtime"]["refused"].get(name))
    assert sum(timing["lateness_histogram_us"].values()) == 1500
    assert set(record.timing_metrics) >= {"timing.lateness_p99", "timing.late_steps", "timing.late_step_fraction",
                                          "timing.sync_command_latency_p99"}
    # on the lockstep wire each frame is stamped as it ends: SYNC ~0.1 ms into the step, the in-process DUT's
    # command ~0.1 ms after its phase (0.5 ms)
    assert 0.0004 <= record.timing_metrics["timing.sync_command_latency_p50"] < 0.001
    assert record.safety["safety.estops"] == 1
    assert record.safety["safety.safe_state_time"] == pytest.approx(0.5)


def test_in_real_time_the_watchdog_and_the_interlock_act_as_in_lockstep():
    silenced = realtime_run({"fault": [{"message": "Heartbeat", "kind": "silence", "start": 0.5, "end": 0.9}],
                             "safety": {"on_watchdog": "continue"}})
    assert silenced.safety["safety.watchdog_trips"] == 1
    assert 0.39 <= silenced.safety["safety.safe_state_time"] <= 0.4
    stepped = realtime_run({}, duration=1.0, goal={"goal": "hold", "theta": [1.0, 0.0], "at": 0.5})
    assert stepped.safety["safety.limit_violations"] >= 1 and stepped.safety["safety.interlock_trips"] == 0


# --- an acceptance run against a DUT process on the hub --------------------------------------------------------

ACCEPTANCE = """
[plan]
name = "hub-acceptance"
plant = "tendril"
mode = "realtime"
duration = 2.0
seed = 5

[operator]
goal = "circumnutation"
bend = 0.6
period = 4.0

[[fault]]
message = "Heartbeat"
kind = "silence"
start = 1.0
end = 1.3

[safety]
on_watchdog = "continue"
estop = [{ at = 1.5, release = 1.8 }]

[dut]
node = "contact.continuum:ContinuumNode"
preset = "tuned-moving"

[[expect]]
metric = "safety.watchdog_trips"
op = "=="
value = 1
id = "REQ-SAF-02"

[[expect]]
metric = "safety.estops"
op = "=="
value = 1
id = "REQ-SAF-04"
"""


def test_an_acceptance_run_against_a_dut_process_writes_a_pack_that_verifies(tmp_path, start_hub, spawn):
    """The DUT process serves the run and then its replay: the log fed back to it over the hub in lockstep."""
    plan = tmp_path / "hub-acceptance.toml"
    plan.write_text(ACCEPTANCE)
    _, port = start_hub("--realtime")
    bus = f"hub:127.0.0.1:{port}"
    dut = spawn([sys.executable, "-m", "contact.continuum", "--bus", bus, "--preset", "tuned-moving", "--runs", "2",
                 "--idle-timeout", "2", "--realtime"], stderr=subprocess.PIPE, text=True)
    pack = tmp_path / "pack.zip"
    accepted = subprocess.run([sys.executable, "-m", "harness.cli", "acceptance", str(plan), "--dut", "external",
                               "--bus", bus, "--heartbeat-timeout", "30", "--out", str(pack), "--no-progress"],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert accepted.returncode == 0, accepted.stdout + accepted.stderr
    assert "takes `--runs 2`" in accepted.stderr
    verified = subprocess.run([sys.executable, "-m", "harness.cli", "acceptance", "verify", str(pack)],
                              capture_output=True, text=True, timeout=60)
    assert verified.returncode == 0 and verified.stdout.startswith("OK: "), verified.stdout + verified.stderr
    with zipfile.ZipFile(pack) as archive:
        result = json.loads(archive.read("runs/hub-acceptance/result.json"))
        provenance = json.loads(archive.read("provenance.json"))
        requirements = json.loads(archive.read("requirements.json"))
        replay = json.loads(archive.read("runs/hub-acceptance/replay.json"))
        index = archive.read("index.html").decode()
    measured = {m["name"]: m["value"] for m in result["measurements"]}
    assert measured["timing.sync_command_latency_p50"] > 0 and result["timing"]["answered_steps"] > 1500
    assert result["dut"]["version"] and provenance["dut_versions"] == [result["dut"]["version"]]
    assert {r["requirement"] for r in requirements["requirements"]} == {"REQ-SAF-02", "REQ-SAF-04"}
    # the log replayed in lockstep against the same DUT process: every step, every answered command compared
    assert replay["against"].startswith(f"the DUT on {bus}") and replay["same_dut"] is True
    assert replay["steps"] == 2000 and replay["command_steps"] >= 1990 and "Real time against lockstep" in index
    assert replay["differences"] == 0, replay      # a DUT process steps on SYNC: its decisions are lockstep's
    assert dut.wait(timeout=30) == 0, dut.stderr.read()


def test_the_same_plan_runs_in_real_time_through_an_slcan_adapter(tmp_path, start_hub, spawn):
    """The hub's SLCAN pty stands in for a USB adapter: the rig on `slcan:` (python-can's stock client, pyserial),
    the DUT process on the hub; only --bus differs from a run on the hub."""
    plan = tmp_path / "slcan.toml"
    plan.write_text(ACCEPTANCE.replace('name = "hub-acceptance"', 'name = "slcan-acceptance"'))
    hub, port = start_hub("--slcan")
    pty = hub.stdout.readline().split(": ", 1)[1].strip()
    spawn([sys.executable, "-m", "contact.continuum", "--bus", f"hub:127.0.0.1:{port}", "--preset", "tuned-moving",
           "--idle-timeout", "5", "--realtime"], stderr=subprocess.PIPE, text=True)
    ran = subprocess.run([sys.executable, "-m", "harness.cli", "run", str(plan), "--dut", "external", "--bus",
                          f"slcan:{pty}?bitrate=1000000", "--heartbeat-timeout", "30", "--out", str(tmp_path),
                          "--no-progress"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    result = json.loads((tmp_path / "slcan-acceptance" / "result.json").read_text())
    assert ran.returncode in (0, 1), ran.stdout + ran.stderr          # judged, not an error
    measured = {m["name"]: m["value"] for m in result["measurements"]}
    assert measured["safety.estops"] == 1 and measured["safety.watchdog_trips"] >= 1
    assert result["timing"]["answered_steps"] > 1500 and result["dut"]["version"]
