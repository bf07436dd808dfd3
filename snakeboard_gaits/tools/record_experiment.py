"""record_experiment: record the experiment topics into a rosbag2 bag until SIGINT/SIGTERM.

Examples
--------
record_experiment -o experiments/run1 --robot config/robot.yaml --gait KD_VS_1
record_experiment --recover experiments/run1     # after a crash: copy what was written
"""
import argparse
import sys
from pathlib import Path

from snakeboard_gaits.nodes.common import run
from snakeboard_gaits.nodes.recorder import Recorder
from snakeboard_gaits.recording import recover_bag, topic_names


def build_parser():
    """Return the argument parser of ``record_experiment``."""
    parser = argparse.ArgumentParser(
        prog='record_experiment', description=__doc__.split('\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Arguments after --ros-args go to the recorder node (e.g. -p use_sim_time:=true).')
    parser.add_argument('-o', '--output', default='',
                        help='bag directory to create (default experiments/exp_<UTC time>)')
    parser.add_argument('--topics', nargs='+', default=topic_names(),
                        help='topics to record (default: the experiment topics)')
    parser.add_argument('--flush-period', type=float, default=0.5,
                        help='seconds between chunk flushes, the most a crash can lose (default 0.5)')
    parser.add_argument('--robot', metavar='ROBOT_YAML',
                        help='robot.yaml: its parameters go into the experiment metadata')
    parser.add_argument('--gait', default='', help='name of the gait being run, for the metadata')
    parser.add_argument('--recover', metavar='BAG',
                        help='do not record: rebuild an interrupted bag into BAG_recovered and exit')
    return parser


def recorder_arguments(args):
    """The recorder node's ROS arguments for the parsed command line."""
    ros_args = ['--ros-args', '-p', f'topics:=[{",".join(args.topics)}]',
                '-p', f'flush_period:={args.flush_period}']
    ros_args += ['-p', f'output:={args.output}'] if args.output else []
    ros_args += ['-p', f'gait:={args.gait}'] if args.gait else []
    return ros_args + (['--params-file', args.robot] if args.robot else [])


def main(argv=None):
    """Entry point; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    user_ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    args = build_parser().parse_args(argv[:len(argv) - len(user_ros_args)])
    if args.recover:
        try:
            output, count = recover_bag(args.recover)
        except (OSError, ValueError) as err:
            print(f'record_experiment: {err}', file=sys.stderr)
            return 1
        print(f'recovered {count} messages into {output}')
        return 0
    if args.robot and not Path(args.robot).is_file():
        print(f'record_experiment: no robot file {args.robot}', file=sys.stderr)
        return 1
    # The user's own --ros-args come last so that they override ours.
    return run(Recorder, ['record_experiment', *recorder_arguments(args), *user_ros_args])


if __name__ == '__main__':
    sys.exit(main())
