"""Regression: replay a recorded candump trace into a fresh bridge core, frame for frame.

test/data/can/cia402_gait_emcy.log was recorded with python-can's logger by
``python -m snakeboard_gaits.drives.sim.trace`` (CiA 402 drives following a gait, then an EMCY in the
rear drive). The drives' frames (marked R) are fed back at their times; every control period the
core must send exactly the recorded frames (marked T). Regenerate the file only for an intended
change of the bridge's output, and say so in the commit.
"""
import itertools
from pathlib import Path

import can
import pytest

from snakeboard_gaits.drives import cia402
from snakeboard_gaits.drives.bridge_core import BridgeCore, SetpointRejected, State
from snakeboard_gaits.drives.config import BridgeConfig
from snakeboard_gaits.drives.sim.trace import gait_setpoint

TRACE = Path(__file__).parent / 'data' / 'can' / 'cia402_gait_emcy.log'
_channels = itertools.count()


def control_periods(messages):
    """Split a trace into [(time, frames the bridge sent, frames it received afterwards)]."""
    periods = []
    for msg in messages:
        if not msg.is_rx:
            if not periods or periods[-1][2]:
                periods.append((msg.timestamp, [], []))
            periods[-1][1].append(msg)
        elif periods:
            periods[-1][2].append(msg)
    return periods


def frames(messages):
    return [(m.arbitration_id, bytes(m.data)) for m in messages]


@pytest.fixture(scope='module')
def recorded():
    messages = list(can.LogReader(str(TRACE)))
    assert len(messages) > 1000
    return messages


def test_trace_is_candump_format_and_names_every_frame(recorded):
    first = TRACE.read_text().splitlines()[0]
    assert first.startswith('(0.000000) can0 ') and '#' in first
    master = 127
    for msg in recorded:
        assert msg.is_rx != cia402.sent_by_master(msg.arbitration_id, master)


def test_replay_reproduces_the_bridge_output(recorded):
    now = [0.0]
    channel = f'trace-replay-{next(_channels)}'
    config = BridgeConfig.from_parameters({'can_interface': 'virtual', 'can_channel': channel})
    core = BridgeCore(config, clock=lambda: now[0])
    spy = can.Bus(interface='virtual', channel=channel)
    core.open()
    try:
        core.activate()
        states = []
        for stamp, sent, received in control_periods(recorded):
            now[0] = stamp
            try:
                core.set_setpoint(*gait_setpoint(stamp))
            except SetpointRejected:
                pass
            core.tick()
            produced = []
            while (msg := spy.recv(0.0)) is not None:
                produced.append(msg)
            assert frames(produced) == frames(sent), f'bridge output differs at t = {stamp:.3f} s'
            for msg in received:
                now[0] = msg.timestamp
                core.on_frame(msg)
            states.append(core.state)
        assert State.ACTIVE in states and states[-1] is State.FAULT
        assert 'EMCY 0x2310' in core.reason and 'rear_joint' in core.reason
    finally:
        core.close()
        spy.shutdown()


def test_trace_shows_the_quick_stop_within_one_period_of_the_emcy(recorded):
    emcy_at = next(m.timestamp for m in recorded if m.arbitration_id == 0x082
                   and cia402.decode_emcy(m.data).code == 0x2310)
    quick = [m.timestamp for m in recorded if m.arbitration_id in (0x201, 0x202) and m.timestamp >= emcy_at
             and cia402.unpack_pdo(cia402.RPDO_MAPPING[0], m.data)[0] == cia402.Controlword.QUICK_STOP]
    assert {m.arbitration_id for m in recorded if m.timestamp in quick[:2]} >= {0x201, 0x202}
    assert quick[0] - emcy_at <= 0.005 + 1e-9
