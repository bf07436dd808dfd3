"""Profile the CAN bridge's control loop (cProfile): ticks per second it reaches and where the time goes.

The bridge core and its real-time loop (BridgeRunner) run in this process with setpoints streaming
at 200 Hz, against both simulated controllers: on a python-can ``virtual`` bus in this process, or
(``--remote``) in a motor_sim process over a loopback python-can-remote server, as in
bench_can.py. Printed: ticks/s achieved and the loop thread's CPU time per tick (frames received
included), with and without the profiler, and the top functions by own time.

Usage: ``.venv/bin/python benchmarks/profile_can_loop.py [--protocol cia402] [--rate 1000] [--seconds 5]
[--remote]``.
"""
import argparse
import cProfile
import io
import pstats
import subprocess
import sys
import threading
import time

import can
import numpy as np

from snakeboard_gaits.drives.bridge_core import BridgeCore, BridgeRunner
from snakeboard_gaits.drives.config import BridgeConfig
from snakeboard_gaits.drives.remote_bus import RemoteBusServer
from snakeboard_gaits.drives.sim import SimControllers, SimRunner


class CountingCore(BridgeCore):
    """The bridge core, counting its ticks."""

    ticks = 0

    def tick(self):
        self.ticks += 1
        super().tick()


class InProcessControllers:
    """Both simulated controllers on a virtual channel of this process."""

    def __init__(self, config):
        self.bus = can.Bus(**config.bus)
        self.runner = SimRunner(SimControllers(config, self.bus))
        self.runner.start()

    def close(self):
        self.runner.stop()
        self.bus.shutdown()


class RemoteControllers:
    """motor_sim in its own process on ``url`` (a python-can-remote server)."""

    def __init__(self, config, url):
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'snakeboard_gaits.tools.motor_sim', '--interface', 'remote', '--channel', url,
             '--protocol', config.protocol, '--status-period', '0'], stdout=subprocess.DEVNULL)
        with can.Bus(interface='remote', channel=url) as listener:   # started: its heartbeats arrive
            if listener.recv(30.0) is None:
                self.close()
                raise RuntimeError('motor_sim sent nothing within 30 s')

    def close(self):
        self.process.terminate()
        self.process.wait(10)


def run(protocol, rate, seconds, profile, url=None):
    """Run the loop for ``seconds`` (over the server at ``url`` if given); returns (results, pstats text)."""
    bus = ({'can_interface': 'virtual', 'can_channel': f'profile-{protocol}-{rate}-{profile}'} if url is None
           else {'can_interface': 'remote', 'can_channel': url})
    params = {'protocol': protocol, **bus, 'can.control_rate': float(rate),
              'can.feedback_timeout_periods': int(rate), 'can.answer_timeout': 5.0, 'can.cia402.sdo_timeout': 2.0,
              'can.drive_heartbeat_timeout': 0.5,
              # this script's setpoint thread competes with the loop: hold after 0.2 s, disable after 2 s
              'can.command_hold_periods': int(0.2 * rate), 'can.command_disable_periods': int(2 * rate)}
    config = BridgeConfig.from_parameters(params)
    sims = InProcessControllers(config) if url is None else RemoteControllers(config, url)
    core = CountingCore(config)
    core.open()
    runner = BridgeRunner(core)
    profiler = cProfile.Profile() if profile else None
    measured = {}

    def loop():
        if profiler is not None:
            profiler.enable()
        cpu = time.thread_time()
        runner.run()
        measured['cpu_per_tick'] = (time.thread_time() - cpu) / max(1, core.ticks)
        if profiler is not None:
            profiler.disable()
    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        core.configure_drives()
        core.activate()
        deadline = time.monotonic() + 10.0
        while core.state.value != 'active':
            if time.monotonic() > deadline:
                raise RuntimeError(f'bridge not active: {core.reason}')
            time.sleep(0.01)
        start_ticks, began = core.ticks, time.monotonic()
        while time.monotonic() - began < seconds:
            t = time.monotonic() - began
            core.set_setpoint(['front_joint', 'rear_joint'], [0.3 * np.sin(3 * t), 0.0], [0.9 * np.cos(3 * t), 0.0])
            time.sleep(0.005)
        measured['rate'] = (core.ticks - start_ticks) / (time.monotonic() - began)
        measured['state'] = core.state.value
    finally:
        runner._stop_event.set()
        thread.join(5.0)
        core.close()
        sims.close()
    text = None
    if profiler is not None:
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats('tottime').print_stats(25)
        text = out.getvalue()
    return measured, text


def main(args=None):
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--protocol', choices=['cia402', 'odrive'], default='cia402')
    parser.add_argument('--rate', type=float, default=1000.0, help='control rate asked for [Hz]')
    parser.add_argument('--seconds', type=float, default=5.0)
    parser.add_argument('--no-profile', action='store_true', help='only the tick rate, without cProfile')
    parser.add_argument('--remote', action='store_true',
                        help='motor_sim in its own process over a loopback python-can-remote server')
    options = parser.parse_args(args)
    server = RemoteBusServer(channel='profile', timeout=20.0) if options.remote else None
    url = None if server is None else server.url
    try:
        plain, _ = run(options.protocol, options.rate, options.seconds, profile=False, url=url)
        print(f'{options.protocol} asked {options.rate:.0f} Hz {"remote" if url else "virtual"}: '
              f'{plain["rate"]:.0f} ticks/s, loop thread CPU {plain["cpu_per_tick"] * 1e6:.0f} us per tick '
              f'(bridge {plain["state"]}), without profiler')
        if not options.no_profile:
            profiled, text = run(options.protocol, options.rate, options.seconds, profile=True, url=url)
            print(f'with cProfile: {profiled["rate"]:.0f} ticks/s (bridge {profiled["state"]})')
            print(text)
    finally:
        if server is not None:
            server.close()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
