"""The package's CAN bridge core against two reference CiA 402 drives it did not write.

The drives (test/cia402_reference_drive.py) follow CiA 301 / CiA 402 to the letter; what the bridge
makes them do is read from the drives themselves (their state, event log, encoders) and from the
wire, never from the bridge's own view alone. The bridge core runs in lockstep with the drives on an
injected clock, one control period (5 ms) per step; its blocking calls (configure, recover) run
while a thread serves bus, drives and ticks in real time, as the node's BridgeRunner does.
The last tests are the bugs this comparison found (clean stop, restarted drives, NMT states).
"""
import math
import threading
import time
import uuid

import can
import numpy as np
import pytest

from snakeboard_gaits.drives.bridge_core import Bridge, BridgeCore, SetpointRejected, State
from snakeboard_gaits.drives.config import BridgeConfig
from snakeboard_gaits.gaits.base import SinusoidGait

import cia402_reference_drive as ref

pytestmark = pytest.mark.can

JOINTS = ['front_joint', 'rear_joint']
NODES = (1, 2)
S = ref.PowerState
DISABLED = (S.SWITCH_ON_DISABLED, S.READY, S.SWITCHED_ON)


class Rig:
    """Bridge core and two reference drives on one virtual bus, and a listener on the wire.

    ``seen`` holds (time, message) of every frame on the bus; ``motors`` the drives' motor positions
    and velocities [increments, /s] after each control period.
    """

    def __init__(self, params=None):
        channel = f'bridge-ref-{uuid.uuid4().hex}'
        self.clock = ref.StepClock()
        self.config = BridgeConfig.from_parameters(
            {'protocol': 'cia402', 'can_interface': 'virtual', 'can_channel': channel, **(params or {})})
        self.drives = ref.DriveBus(can.Bus(interface='virtual', channel=channel), NODES, clock=self.clock)
        self.listener = can.Bus(interface='virtual', channel=channel)
        self.seen = []
        self.motors = []
        self.core = BridgeCore(self.config, clock=self.clock)
        self.core.open()
        self.bridge_alive = True

    # ---- running ----------------------------------------------------------------------------------

    def serve_while(self, call):
        """Return ``call()`` (a blocking bridge call) while a thread, in real time, lets the drives
        run, the core receive and tick every control period.

        The clock follows the wall clock but by at most a period per pass: a stall of this loaded
        machine slows both sides down alike instead of looking like a silent bridge to the drives.
        """
        stop = threading.Event()

        def serve():
            last = time.monotonic()
            next_tick = self.clock.now
            while not stop.is_set():
                now = time.monotonic()
                self.clock.now += min(now - last, self.config.control_period)
                last = now
                self.drives.poll()
                if self.clock.now >= next_tick:
                    self.core.tick()
                    next_tick += self.config.control_period
                self.core.receive(0.0005)
                self._record()

        thread = threading.Thread(target=serve, name='serve', daemon=True)
        thread.start()
        try:
            return call()
        finally:
            stop.set()
            thread.join()
            self.drives.poll(self.clock.now)     # what the call sent last (e.g. NMT start)
            self._record()

    def step(self, setpoint=None):
        """One control period: the drives reach it, the bridge ticks, the drives take its frames."""
        self.clock.now += self.config.control_period
        self.drives.poll()
        if self.bridge_alive:
            if setpoint is not None:
                try:
                    self.core.set_setpoint(*setpoint(self.clock.now))
                except SetpointRejected:
                    pass   # not accepting (e.g. estop): the tests look at what the drives do
            self.core.tick()
        self.drives.poll()
        self._record()
        return self.core.snapshot()

    # the loop interface of snakeboard_gaits.drives.bridge_core.Bridge
    run_blocking = serve_while

    def wait_for(self, predicate, timeout):
        start = self.clock.now
        while not predicate():
            if self.clock.now - start >= timeout:
                return False
            self.step()
        return True

    def is_alive(self):
        return self.bridge_alive

    def stop(self):
        """Nothing runs between steps."""

    def run(self, seconds, setpoint=None):
        """Snapshots of ``seconds`` of control periods."""
        return [self.step(setpoint) for _ in range(int(round(seconds / self.config.control_period)))]

    def run_until(self, predicate, seconds, setpoint=None, what='the condition'):
        """Step until ``predicate()``; return the time it took. Fails after ``seconds``."""
        start = self.clock.now
        while not predicate():
            assert self.clock.now - start < seconds, \
                f'no {what} within {seconds} s: bridge {self.core.state.value} ({self.core.reason}); {self.status()}'
            self.step(setpoint)
        return self.clock.now - start

    def _record(self):
        msg = self.listener.recv(0.0)
        while msg is not None:
            self.seen.append((self.clock.now, msg))
            msg = self.listener.recv(0.0)
        self.motors.append((self.clock.now, [(self.drives[n].motor.p, self.drives[n].motor.v) for n in NODES]))

    def configure(self):
        self.serve_while(self.core.configure_drives)

    def activate(self):
        self.core.activate()
        self.run_until(lambda: self.core.state is State.ACTIVE, 2.0, what='active bridge')

    def close(self):
        self.core.close()
        self.drives.bus.shutdown()
        self.listener.shutdown()

    # ---- looking at the drives and the wire -------------------------------------------------------

    def status(self):
        return self.drives.status().replace('\n', '; ')

    def enabled(self):
        return all(self.drives[n].state is S.OPERATION_ENABLED for n in NODES)

    def stopped(self):
        return all(not self.drives[n].motor.powered for n in NODES)

    def frames(self, can_id, since=-math.inf):
        """(time, data) of the frames with ``can_id`` seen at or after ``since``."""
        return [(t, bytes(m.data)) for t, m in self.seen if m.arbitration_id == can_id and t >= since]

    def emcy_codes(self, node, since=-math.inf):
        return [int.from_bytes(d[:2], 'little') for _, d in self.frames(ref.EMCY_BASE + node, since)]

    def joint(self, node):
        """The joint angle [rad] the drive's own encoder (6064h) gives, through the configured belt."""
        i = NODES.index(node)
        ratio = self.config.raw['transmission.belt_ratio'][i]
        counts = self.config.raw['transmission.encoder_counts_per_rev'][i]
        return 2 * math.pi * self.drives[node].value(0x6064) / (counts * ratio)

    def motor_trace(self, node, since):
        """(times, positions, velocities) of a drive's motor from ``since`` on."""
        i = NODES.index(node)
        rows = [(t, m[i][0], m[i][1]) for t, m in self.motors if t >= since]
        return tuple(np.array(c) for c in zip(*rows))


@pytest.fixture
def rig():
    """Configured and active: both drives enabled, holding where they are."""
    r = Rig()
    r.configure()
    r.activate()
    yield r
    r.close()


def stream(positions):
    return lambda t: (JOINTS, list(positions), [0.0, 0.0])


def sweep(rate, start):
    """Both joints moving at ``rate`` rad/s in opposite directions from time ``start``."""
    return lambda t: (JOINTS, [rate * (t - start), -rate * (t - start)], [rate, -rate])


# ---- configuration, activation, tracking ----------------------------------------------------------

def test_configuration_succeeds_without_an_sdo_abort_and_lands_in_the_dictionary():
    r = Rig()
    try:
        r.configure()
        raw = r.config.raw
        consumer = raw['can.cia402.master_id'] << 16 | round(raw['can.drive_heartbeat_timeout'] * 1000)
        for n in NODES:
            drive = r.drives[n]
            assert drive.log.all('sdo_abort') == [] and r.emcy_codes(n) == []
            assert drive.nmt == ref.NMT_OPERATIONAL and drive.value(0x6060) == 8
            assert drive.value(0x1016, 1) == consumer
            assert drive.value(0x1017) == round(raw['can.cia402.drive_heartbeat_period'] * 1000)
            rpdos = [[drive.value(0x1600 + k, s) >> 16 for s in range(1, drive.value(0x1600 + k) + 1)]
                     for k in range(4) if not drive.value(0x1400 + k, 1) & ref.PDO_INVALID]
            tpdos = [[drive.value(0x1A00 + k, s) >> 16 for s in range(1, drive.value(0x1A00 + k) + 1)]
                     for k in range(4) if not drive.value(0x1800 + k, 1) & ref.PDO_INVALID]
            assert any({0x6040, 0x607A} <= set(m) for m in rpdos), rpdos
            assert any({0x6041, 0x6064} <= set(m) for m in tpdos), tpdos
    finally:
        r.close()


def test_activate_enables_both_in_csp_holding_their_position(rig):
    before = [rig.drives[n].value(0x6064) for n in NODES]
    rig.run(0.2)
    for n, p in zip(NODES, before):
        drive = rig.drives[n]
        assert drive.state is S.OPERATION_ENABLED and drive.value(0x6061) == 8
        assert drive.value(0x6041) & 0x1000, 'statusword bit 12: following the csp target'
        assert abs(drive.value(0x6064) - p) <= 2
    assert rig.core.state is State.ACTIVE


def test_setpoints_are_followed_by_the_motors():
    """A 0.6 / 0.4 rad, 1 Hz gait (peak 3.8 rad/s, 24 rad/s^2): the drives' own encoders stay within
    0.03 rad of it. The target takes effect at the SYNC after the setpoint and the feedback is a
    period old (about 1.5 periods, 0.028 rad at the peak velocity); the joint states the bridge
    reports are the encoders of one period earlier (the TPDO of the previous SYNC) to the count."""
    r = Rig()
    try:
        r.configure()
        r.activate()
        gait = SinusoidGait([[0.0], [0.0]], [[0.6], [0.4]], period=1.0)
        r.run(0.5, lambda t: (JOINTS, list(gait.evaluate(0.0)[0]), [0.0, 0.0]))
        start = r.clock.now
        errors, reported, truth = [], [], np.array([r.joint(n) for n in NODES])
        for _ in range(400):
            snap = r.step(lambda t: (JOINTS, list(gait.evaluate(t - start)[0]), list(gait.evaluate(t - start)[1])))
            # The TPDO of the previous SYNC: the encoder one period ago, to the count (1.3e-4 rad).
            reported.append(np.max(np.abs(truth - np.array(snap.position))))
            truth = np.array([r.joint(n) for n in NODES])
            errors.append(np.max(np.abs(truth - gait.evaluate(r.clock.now - start)[0])))
            assert snap.state is State.ACTIVE, snap.reason
        assert max(errors) < 0.03
        assert max(reported) < 2e-4
        assert max(errors) > 0.001, 'the motors moved'
        assert r.emcy_codes(1) == r.emcy_codes(2) == [], 'no PDO length, SYNC or other error on the way'
    finally:
        r.close()


# ---- stops and recovery ---------------------------------------------------------------------------

def test_estop_quick_stops_both_without_a_position_step(rig):
    start = rig.clock.now
    rig.run(0.3, sweep(2.0, start))
    rig.run(0.2, sweep(2.0, start))                    # at 2 rad/s
    t_stop = rig.clock.now
    ok, _ = rig.core.estop()
    assert ok
    rig.step()
    assert all(rig.drives[n].state is S.QUICK_STOP_ACTIVE for n in NODES), rig.status()
    rig.run_until(rig.stopped, 0.5, what='standstill')
    for n in NODES:
        drive = rig.drives[n]
        t, p, v = rig.motor_trace(n, t_stop - 0.01)
        dt = np.diff(t)
        assert abs(v[0]) > 0.9 * 2.0 * 3 * 16384 / (2 * math.pi), 'it was moving at 2 rad/s'
        assert np.max(np.abs(np.diff(v)) / dt) <= drive.value(0x6085) * 1.01, 'no faster than the quick stop ramp'
        assert np.max(np.abs(np.diff(p)) / dt) <= abs(v[0]) * 1.01, 'no position step'
        assert drive.state is S.SWITCH_ON_DISABLED and drive.log.codes('state', since=t_stop)[:2] == [11, 12]
        assert rig.emcy_codes(n) == []


def test_recover_after_estop_reenables_at_the_measured_position(rig):
    start = rig.clock.now
    rig.run(0.5, sweep(2.0, start))
    rig.core.estop()
    rig.run_until(rig.stopped, 0.5, what='standstill')
    rig.run(0.1)
    ok, message = rig.core.recover()
    assert ok, message
    rig.run_until(rig.enabled, 1.0, what='both drives enabled')
    t_enabled = rig.clock.now
    rig.run(0.2)
    assert rig.core.state is State.ACTIVE
    for n in NODES:
        drive = rig.drives[n]
        _, p, _ = rig.motor_trace(n, t_enabled)
        assert np.ptp(p) <= 2, 'enabled where it stood: no jump to a stale target'
        assert abs(drive.value(0x607A) - drive.value(0x6064)) <= 2


def test_deactivate_disables_both_without_a_fault(rig):
    t = rig.clock.now
    rig.core.deactivate()
    rig.run(0.3)
    for n in NODES:
        assert rig.drives[n].state in DISABLED and not rig.drives[n].motor.powered
        assert rig.drives[n].fault_code == 0 and rig.emcy_codes(n, since=t) == []


def test_a_dead_bridge_stops_both_drives_by_heartbeat_loss(rig):
    """The bridge stops (no frame at all): each drive's consumer heartbeat time (1016h, from
    can.drive_heartbeat_timeout) after the bridge's last heartbeat it sends EMCY 0x8130 and starts
    its fault reaction (6007h = 1), within one period more; the motor is at rest after the quick stop
    ramp (605Eh = 2) from its speed, within one period more."""
    start = rig.clock.now
    rig.run(0.4, sweep(1.0, start))
    speed = max(abs(rig.drives[n].motor.v) for n in NODES)
    rig.bridge_alive = False
    rig.run_until(rig.stopped, 1.0, what='both drives stopped')
    last_heartbeat = rig.frames(0x700 + rig.config.raw['can.cia402.master_id'])[-1][0]
    period = rig.config.control_period
    for n in NODES:
        reaction = next(e.t for e in rig.drives[n].log.all('state', since=last_heartbeat) if e.code == 13)
        assert reaction - last_heartbeat <= rig.config.raw['can.drive_heartbeat_timeout'] + period + 1e-9
        assert ref.EMCY_HEARTBEAT in rig.emcy_codes(n, since=last_heartbeat)
        assert rig.drives[n].state is S.FAULT
    assert rig.clock.now - reaction <= speed / rig.drives[1].value(0x6085) + period + 1e-9
    assert speed > 5000, 'they were moving'


def test_a_clean_close_leaves_both_drives_disabled_without_a_fault(rig):
    """Issue 9.3: the clean stop clears 1016h:1 before its heartbeat ends; before, one consumer time
    after close() each drive sent EMCY 0x8130 and faulted (6007h = 1)."""
    rig.run(0.1)
    t = rig.clock.now
    Bridge(rig.core, rig).shutdown()            # what SIGINT does
    rig.bridge_alive = False
    rig.run(5 * rig.config.raw['can.drive_heartbeat_timeout'])
    for n in NODES:
        assert rig.drives[n].state in DISABLED and not rig.drives[n].motor.powered, rig.status()
        assert rig.emcy_codes(n, since=t) == []


# ---- drives that went through something -----------------------------------------------------------

def test_a_rebooted_drive_faults_the_bridge_and_recover_answers_once_both_are_enabled(rig):
    """Issue 13.11: a power-cycled drive (boot-up, default dictionary, pre-operational) is configured
    again by recover, which answers success only with both drives enabled."""
    rig.run(0.2, stream([0.2, -0.2]))
    rig.drives[2].power_cycle(rig.clock.now)
    rig.run_until(lambda: rig.core.state is State.FAULT, 0.2, what='bridge fault')
    rig.run(0.1)
    ok, message = Bridge(rig.core, rig).enable('recover')
    assert ok, message
    assert rig.enabled() and rig.core.state is State.ACTIVE, f'recover answered {message!r}: {rig.status()}'
    rig.run(0.5)
    assert rig.enabled() and rig.core.state is State.ACTIVE, rig.core.reason


def test_recover_after_a_heartbeat_loss_reenables_both():
    """After a heartbeat loss the drives fault and (1029h:1 = 0) drop to pre-operational, where no RPDO
    is processed: recover must bring them back to operational before it can enable them."""
    r = Rig()
    try:
        r.configure()
        r.activate()
        r.bridge_alive = False                      # the bridge's thread is held up
        r.run(1.5 * r.config.raw['can.drive_heartbeat_timeout'])
        assert all(r.drives[n].state is S.FAULT for n in NODES)
        r.bridge_alive = True
        r.run_until(lambda: r.core.state is State.FAULT, 0.5, what='bridge fault')
        # Their EMCY 0x8130 says so before a heartbeat shows them pre-operational (the second of those
        # may come only after an operator's recover, which then left one drive without PDOs).
        assert sorted(d.node_id for d in r.core.drives_to_configure()) == sorted(NODES)
        ok, message = Bridge(r.core, r).enable('recover')
        assert ok, message
        assert r.enabled() and r.core.state is State.ACTIVE, r.status()
    finally:
        r.close()


def test_configure_takes_a_drive_out_of_nmt_stopped():
    """A drive left in NMT stopped serves no SDO (CiA 301): configure sends it pre-operational first."""
    r = Rig()
    try:
        r.listener.send(can.Message(arbitration_id=0x000, data=[ref.NMT_STOP, 0], is_extended_id=False))
        r.drives.poll(r.clock.now)
        assert all(r.drives[n].nmt == ref.NMT_STOPPED for n in NODES)
        r.configure()
        r.activate()
        assert r.enabled()
    finally:
        r.close()
