"""identify_model: fit j, m0, j0 (m too, given the total mass) and the joint zero offsets to bags.

The reduced model's prediction from the recorded joint states is fitted (scipy least squares) to the
measured poses of every BAG at once. The motion only determines the ratios j/m, m0/m, j0/m: m stays
at its configured value, or with --total-mass (the weighed board, 2 m + m0) it is fitted as well.
Writes robot.yaml with the fitted values (comments kept) and the transmission zero offsets corrected.
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from snakeboard_gaits.analysis.experiment import load_experiment
from snakeboard_gaits.analysis.identify import identify, updated_robot_yaml
from snakeboard_gaits.mechanics import PARAMETERS
from snakeboard_gaits.recording import load_robot_config


def build_parser():
    """Return the argument parser of ``identify_model``."""
    parser = argparse.ArgumentParser(prog='identify_model', description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='bag directories with measured_pose')
    parser.add_argument('--robot', metavar='ROBOT_YAML',
                        help='robot.yaml to start from and update (default: the first bag\'s stored '
                             'configuration)')
    parser.add_argument('-o', '--output', default='robot_identified.yaml',
                        help='updated robot.yaml to write (default robot_identified.yaml)')
    parser.add_argument('--total-mass', type=float, metavar='KG',
                        help='the weighed board, 2 m + m0 [kg]: fit m too (default: m as configured)')
    parser.add_argument('--force', action='store_true', help='overwrite --output if it exists')
    return parser


def robot_text_and_config(robot_path, experiments):
    """The robot.yaml text to update and its parameters (from the file, else the first bag)."""
    if robot_path:
        return Path(robot_path).read_text(), load_robot_config(robot_path)
    robot = experiments[0].metadata.get('robot')
    if not robot:
        raise ValueError('no robot configuration stored with the bag; pass --robot')
    return yaml.safe_dump({'/**': {'ros__parameters': robot}}, sort_keys=False), robot


def result_table(start, result):
    """Text table: each fitted quantity, its start value, the fit and the 1-sigma uncertainty."""
    lines = [f'{"":10s} {"start":>12s} {"fitted":>12s} {"1 sigma":>12s}']
    for name in result.names:
        initial = start.get(name, 0.0)
        lines.append(f'{name:10s} {initial:12.6g} {result.values[name]:12.6g} {result.sigma[name]:12.2g}')
    lines.append(f'residual RMS: position {result.rms_position:.3g} m, heading {result.rms_heading:.3g} rad '
                 f'(cost {result.cost_start:.3g} -> {result.cost_final:.3g})')
    return '\n'.join(lines)


def main(argv=None):
    """Entry point; returns the process exit code."""
    args = build_parser().parse_args(argv)
    output = Path(args.output)
    if output.exists() and not args.force:
        print(f'identify_model: {output} exists; pass --force to overwrite it', file=sys.stderr)
        return 1
    try:
        experiments = [load_experiment(bag) for bag in args.bags]
        text, robot = robot_text_and_config(args.robot, experiments)
        if robot.get('system', 'vis') != 'vis':
            raise ValueError('identification fits the VIS parameters; the robot is not a vis')
        params = {name: float(robot[name]) for name in PARAMETERS['vis'] if name in robot}
        result = identify(experiments, params, total_mass=args.total_mass)
        updated = updated_robot_yaml(text, result, robot.get('transmission'))
    except (OSError, ValueError, KeyError) as err:
        print(f'identify_model: {err}', file=sys.stderr)
        return 1
    print(result_table(params, result))
    offsets = np.degrees([result.values['offset1'], result.values['offset2']])
    print(f'joint zero offsets: {offsets[0]:+.3f} deg, {offsets[1]:+.3f} deg (true = recorded + offset)')
    output.write_text(updated)
    print(f'wrote {output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
