"""motor_sim's command line: fault specifications, stdin commands, errors that exit cleanly."""
import argparse
import io
import subprocess
import sys

import can
import pytest

from snakeboard_gaits.drives.config import BridgeConfig
from snakeboard_gaits.drives.sim import SimControllers
from snakeboard_gaits.tools import motor_sim


def test_fault_specifications_parse_or_explain():
    assert motor_sim.parse_fault('emcy:rear_joint:2.5:0x8611') == (2.5, 'emcy', 'rear_joint', 0x8611)
    assert motor_sim.parse_fault('delay:front_joint:1:0.2') == (1.0, 'delay', 'front_joint', 0.2)
    assert motor_sim.parse_fault('silent:front_joint:0') == (0.0, 'silent', 'front_joint', None)
    for bad in ('meltdown:front_joint:1', 'emcy:front_joint', 'emcy:front_joint:soon'):
        with pytest.raises(argparse.ArgumentTypeError):
            motor_sim.parse_fault(bad)


def test_stdin_commands_inject_and_report_errors(capsys):
    config = BridgeConfig.from_parameters({'protocol': 'odrive', 'can_channel': 'motor-sim-cli'})
    bus = can.Bus(interface='virtual', channel='motor-sim-cli')
    try:
        sims = SimControllers(config, bus)
        motor_sim.read_commands(sims, io.StringIO('axis_error rear_joint 0x20\nstatus\nemcy elbow\n\n'))
        assert sims.controllers[1].axis_error == 0x20 and sims.controllers[0].axis_error == 0
        out, err = capsys.readouterr()
        assert 'injected axis_error rear_joint 0x20' in out and 'rear_joint: IDLE' in out
        assert "unknown joint 'elbow'" in err
    finally:
        bus.shutdown()


def test_bad_arguments_exit_with_a_message():
    result = subprocess.run([sys.executable, '-m', 'snakeboard_gaits.tools.motor_sim', '--interface', 'virtual',
                             '--fault', 'emcy:elbow:1'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "unknown joint 'elbow'" in result.stderr
    help_text = subprocess.run([sys.executable, '-m', 'snakeboard_gaits.tools.motor_sim', '--help'],
                               capture_output=True, text=True, timeout=60).stdout
    assert '--fault' in help_text and 'drop_heartbeats' in help_text
