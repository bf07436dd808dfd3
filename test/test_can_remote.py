"""Separate processes on one bus through python-can-remote (bound to 127.0.0.1), and on socketcan
vcan0 where the kernel has it: the bridge node, motor_sim and an observer. The bridge killed with
SIGKILL -> the drives stop by themselves; SIGTERM / SIGINT -> the bridge disables them before it
exits.

Margins for the relay (frames occasionally ~80 ms late on this machine): drive heartbeat consumer /
ODrive watchdog 0.2 s, feedback staleness 40 periods (0.2 s).
"""
import re
import signal
import socket
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

import can
import pytest
import yaml
from sensor_msgs.msg import JointState

from ros_helpers import ROBOT_YAML, NodeProcess, harness, wait_until  # noqa: F401 - the fixture
from snakeboard_gaits.drives import cia402, odrive
from snakeboard_gaits.drives.config import BridgeConfig, load_parameters
from snakeboard_gaits.nodes.common import SETPOINT_QOS

DRIVE_TIMEOUT = 0.2
STOP_BOUND = DRIVE_TIMEOUT + 0.5   # consumer/watchdog time + relay delay + motor_sim status period


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture
def remote_server():
    """A python-can-remote server on 127.0.0.1 sharing one virtual channel; yields its URL."""
    port = free_port()
    log = tempfile.TemporaryFile()
    server = subprocess.Popen([sys.executable, '-m', 'can_remote', '-i', 'virtual', '-c', f'remote-{port}',
                               '-H', '127.0.0.1', '-p', str(port)], stdout=log, stderr=subprocess.STDOUT)

    def accepting():
        try:
            socket.create_connection(('127.0.0.1', port), timeout=0.2).close()
            return True
        except OSError:
            return False
    wait_until(accepting, 10.0, interval=0.05, what='the python-can-remote server')
    yield f'ws://127.0.0.1:{port}/'
    server.terminate()
    server.wait(10)


def config_file(tmp_path, protocol, interface, channel):
    document = yaml.safe_load(ROBOT_YAML.read_text())
    block = document['/**']['ros__parameters']
    block.update({'protocol': protocol, 'can_interface': interface, 'can_channel': channel})
    can_section = block['can']
    can_section.update({'drive_heartbeat_timeout': DRIVE_TIMEOUT, 'feedback_timeout_periods': 40})
    can_section['cia402']['sdo_timeout'] = 2.0
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


class Observer:
    """A third client on the shared bus, collecting every frame with its receive time (own thread)."""

    def __init__(self, interface, channel):
        self.bus = can.Bus(interface=interface, channel=channel)
        self.frames = []
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        while not self._stop.is_set():
            msg = self.bus.recv(0.05)
            if msg is not None:
                self.frames.append((time.monotonic(), msg))

    def since(self, t0):
        return [m for t, m in list(self.frames) if t >= t0]

    def close(self):
        self._stop.set()
        self._reader.join()
        self.bus.shutdown()


def sim_states(output):
    """Per status line of motor_sim: [(front stopped?, rear stopped?)]."""
    return [tuple(s == 'stopped' for s in re.findall(r'(stopped|driven)', line))
            for line in output.splitlines() if line.startswith('motor_sim: front_joint')]


@pytest.mark.parametrize('protocol', ['cia402', 'odrive'])
def test_bridge_and_motor_sim_in_separate_processes(protocol, remote_server, tmp_path, harness):  # noqa: F811
    run_end_to_end(protocol, 'remote', remote_server, tmp_path, harness)


@pytest.mark.parametrize('protocol', ['cia402', 'odrive'])
def test_the_same_on_socketcan_vcan0(protocol, tmp_path, harness):  # noqa: F811
    if not Path('/sys/class/net/vcan0').exists():
        pytest.skip('no vcan0 on this machine (modprobe vcan; ip link add dev vcan0 type vcan; '
                    'ip link set up vcan0)')
    run_end_to_end(protocol, 'socketcan', 'vcan0', tmp_path, harness)


def run_end_to_end(protocol, interface, channel, tmp_path, harness):  # noqa: F811
    """Setpoints -> joint_states across processes, SIGKILL -> drives stop, SIGTERM -> disabled."""
    path = config_file(tmp_path, protocol, interface, channel)
    sim_log = tempfile.TemporaryFile(mode='w+')
    sim = subprocess.Popen([sys.executable, '-m', 'snakeboard_gaits.tools.motor_sim',
                            '--config', str(path), '--status-period', '0.1'],
                           stdout=sim_log, stderr=subprocess.STDOUT, text=True)
    observer = Observer(interface, channel)
    bridge = None
    try:
        states = harness.collect(JointState, 'joint_states')
        bridge = NodeProcess('can_bridge_node', params_files=[path], parameters={'autostart': 'true'})
        publisher = harness.node.create_publisher(JointState, 'joint_setpoints', SETPOINT_QOS)
        harness.wait_for_subscribers(publisher)
        target = [0.25, -0.15]

        def reached():
            publisher.publish(JointState(name=['front_joint', 'rear_joint'], position=target))
            return states and all(abs(p - t) < 0.01 for p, t in zip(states[-1].position, target))
        wait_until(reached, 20.0, interval=0.01, what='joint_states at the setpoint')
        # joint_states reflect the simulated motors (motor_sim prints motor revolutions).
        time.sleep(0.3)
        sim_log.seek(0)
        revs = [float(v) for v in re.findall(r'pos=(-?[0-9.]+) rev', sim_log.read().splitlines()[-1])]
        transmissions = BridgeConfig.from_parameters(load_parameters(path)).transmissions
        assert [t.to_joint(r * t.units_per_rev) for t, r in zip(transmissions, revs)] == \
            pytest.approx(list(states[-1].position), abs=0.01)

        bridge.process.kill()                      # SIGKILL: no chance to disable anything
        bridge.process.wait(10)
        killed = time.monotonic()
        time.sleep(STOP_BOUND)   # the drives' own timeouts at work: nothing to poll for
        sim_log.seek(0)
        lines = sim_states(sim_log.read())
        assert lines and lines[-1] == (True, True), 'drives still driven after the bridge died'
        late = observer.since(killed + DRIVE_TIMEOUT + 0.3)
        if protocol == 'cia402':
            emcy = {m.arbitration_id - cia402.EMCY_BASE for m in observer.since(killed)
                    if m.arbitration_id in (0x81, 0x82)
                    and cia402.decode_emcy(m.data).code == cia402.EMCY_HEARTBEAT_ERROR}
            assert emcy == {1, 2}
        else:
            beats = [odrive.decode_heartbeat(m.data) for m in late
                     if odrive.split_id(m.arbitration_id)[1] == odrive.Cmd.HEARTBEAT]
            assert beats and all(error & odrive.WATCHDOG_TIMER_EXPIRED and state is odrive.AxisState.IDLE
                                 for error, state in beats)

        # A new bridge clears the faults on activation; SIGTERM then disables the drives.
        states.clear()
        bridge = NodeProcess('can_bridge_node', params_files=[path], parameters={'autostart': 'true'})
        wait_until(lambda: len(states) > 5, 20.0, what='joint_states of the second bridge')
        try:
            wait_until(lambda: (sim_log.seek(0), sim_states(sim_log.read())[-1] == (False, False))[1], 10.0,
                       what='the drives enabled again')
        except AssertionError as error:
            raise AssertionError(f'{error}: {bridge.output()}') from None
        stop_sent = time.monotonic()
        # Either signal disables the drives: SIGTERM (a service manager) and SIGINT (Ctrl-C).
        code, output = bridge.stop(sig=signal.SIGTERM if protocol == 'cia402' else signal.SIGINT)
        time.sleep(0.3)   # frames still in the relay
        assert code == 0, output
        after = observer.since(stop_sent)
        if protocol == 'cia402':
            words = [cia402.unpack_pdo(cia402.RPDO_MAPPING[0], m.data)[0] for m in after
                     if m.arbitration_id in (0x201, 0x202)]
            assert words and words[-1] == cia402.Controlword.SHUTDOWN
            reported = [cia402.decode_statusword(cia402.unpack_pdo(cia402.TPDO_MAPPING[0], m.data)[0])
                        for m in after if m.arbitration_id in (0x181, 0x182)]
            assert reported[-2:] == [cia402.State402.READY_TO_SWITCH_ON] * 2
        else:
            idle = [m for m in after if odrive.split_id(m.arbitration_id)[1] == odrive.Cmd.SET_AXIS_STATE
                    and m.data[0] == odrive.AxisState.IDLE]
            assert {odrive.split_id(m.arbitration_id)[0] for m in idle} == {1, 2}, \
                (output, sorted({odrive.split_id(m.arbitration_id) for m in after}))
        bridge = None
    finally:
        if bridge is not None:
            bridge.stop()
        observer.close()
        sim.terminate()
        sim.wait(10)
