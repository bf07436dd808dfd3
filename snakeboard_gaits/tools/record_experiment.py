"""record_experiment: record the experiment topics into a rosbag2 bag until SIGINT/SIGTERM.

Examples
--------
record_experiment -o experiments/run1 --robot config/robot.yaml --gait KD_VS_1
record_experiment --recover experiments/run1     # after a crash: copy what was written
"""
import argparse
import sys

import rclpy
from rclpy.parameter import Parameter
from rosbags.rosbag2 import WriterError

from snakeboard_gaits.nodes.recorder import Recorder, record_until_shutdown
from snakeboard_gaits.recording import (EXPERIMENT_TOPICS, experiment_metadata, load_robot_config,
                                        recover_bag)


def build_parser():
    """Return the argument parser of ``record_experiment``."""
    parser = argparse.ArgumentParser(
        prog='record_experiment', description=__doc__.split('\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='Unparsed arguments after --ros-args go to rclpy (e.g. -p use_sim_time:=true).')
    parser.add_argument('-o', '--output', default='',
                        help='bag directory to create (default experiments/exp_<UTC time>)')
    parser.add_argument('--topics', nargs='+', default=[name for name, _ in EXPERIMENT_TOPICS],
                        help='topics to record (default: the experiment topics)')
    parser.add_argument('--flush-period', type=float, default=0.5,
                        help='seconds between chunk flushes, the most a crash can lose (default 0.5)')
    parser.add_argument('--robot', metavar='ROBOT_YAML',
                        help='robot.yaml whose parameters go into the experiment metadata')
    parser.add_argument('--gait', help='name of the gait being run, for the metadata')
    parser.add_argument('--recover', metavar='BAG',
                        help='do not record: rebuild an interrupted bag into BAG_recovered and exit')
    return parser


def main(argv=None):
    """Entry point; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    ros_args = argv[argv.index('--ros-args'):] if '--ros-args' in argv else []
    args = build_parser().parse_args(argv[:len(argv) - len(ros_args)])
    if args.recover:
        try:
            output, count = recover_bag(args.recover)
        except (OSError, ValueError) as err:
            print(f'record_experiment: {err}', file=sys.stderr)
            return 1
        print(f'recovered {count} messages into {output}')
        return 0
    try:
        robot = load_robot_config(args.robot) if args.robot else {}
    except (OSError, ValueError) as err:
        print(f'record_experiment: {err}', file=sys.stderr)
        return 1
    rclpy.init(args=['record_experiment', *ros_args])
    overrides = [Parameter('output', value=args.output),
                 Parameter('topics', value=args.topics),
                 Parameter('flush_period', value=args.flush_period)]
    try:
        node = Recorder(metadata=experiment_metadata(gait={'name': args.gait} if args.gait else None,
                                                     robot=robot),
                        parameter_overrides=overrides)
    except (OSError, ValueError, WriterError) as err:  # e.g. the bag exists: record nothing
        print(f'record_experiment: {err}', file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    counts = record_until_shutdown(node)
    print(f'bag closed: {node.bag.path} ({sum(counts.values())} messages)', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
