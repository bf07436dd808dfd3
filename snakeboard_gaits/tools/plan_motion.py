"""Plan rest-to-rest gait cycles that move the board from a start pose to a goal pose (odom, m and rad)
within robot.yaml's joint limits and singular margin, and print the plan: one line per cycle (its
predicted pose after it and its effort), or with --json one object with `cycles` (each with the gait
parameters, phi1/phi2 as the gait generator's expressions and `predicted` x, y, theta) and
`predicted_final`. Open loop on the model: what the motion_planner node starts from and re-plans.

Examples:
  plan_motion --goal 0.5 0.2 1.57
  plan_motion --goal 1 0 0 --start 0 0 3.14 --json
  plan_motion --goal 0.3 0 0 --param m0=1 --param j0=0.01 --png plan.png
"""
import argparse
import json

import numpy as np

from ..config import load_parameters
from . import cli


def build_parser():
    from ..planning.cycles import RestToRestFamily
    from ..planning.planner import MAX_CYCLES
    parser = cli.accept_negative_numbers(
        argparse.ArgumentParser(prog='plan_motion', description=__doc__, formatter_class=cli.Formatter))
    cli.add_model_arguments(parser)
    parser.add_argument('--goal', type=float, nargs=3, required=True, metavar=('X', 'Y', 'THETA'),
                        help='goal pose in odom [m, m, rad]')
    parser.add_argument('--start', type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=('X', 'Y', 'THETA'),
                        help='start pose in odom [m, m, rad], the board at rest')
    parser.add_argument('--period', type=float, default=RestToRestFamily.period, help='duration of one cycle [s]')
    parser.add_argument('--max-cycles', type=int, default=MAX_CYCLES, help='most cycles a plan may have')
    parser.add_argument('--png', help='also draw the plan (path, snapshots of the board, goal) into this PNG')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)

    def work():
        from ..gaits.feasibility import Limits
        from ..planning.cycles import CycleMap, RestToRestFamily
        from ..planning.planner import PlanningError, plan
        if not (np.isfinite(args.period) and args.period > 0):
            raise ValueError(f'--period must be a positive number of seconds, got {args.period}')
        model = cli.model_from_arguments(args)
        family = RestToRestFamily(period=args.period)
        cycle_map = CycleMap(model, family, Limits.from_parameters(load_parameters(args.config)))
        try:
            planned = plan(cycle_map, args.start, args.goal, max_cycles=args.max_cycles)
        except PlanningError as error:
            raise ValueError(str(error)) from None
        out = planned.summary(family)
        if args.png:
            from ..visualization.plan import draw_plan
            draw_plan(args.png, model, planned)
        if args.json:
            print(json.dumps(out))
            return
        goal = out['goal']
        print(f"{len(out['cycles'])} cycles of {args.period:g} s to x = {goal['x']:+.4f} m, y = {goal['y']:+.4f} m, "
              f"theta = {goal['theta']:+.4f} rad (planned in {out['planning_time'] * 1e3:.0f} ms):")
        for cycle in out['cycles']:
            p = cycle['predicted']
            print(f"  cycle {cycle['index']:>2}: after it x = {p['x']:+.4f}  y = {p['y']:+.4f}  "
                  f"theta = {p['theta']:+.4f}   effort {cycle['effort']:.3g} rad^2/s")
        final = out['predicted_final']
        print(f"  predicted final: x = {final['x']:+.6f}  y = {final['y']:+.6f}  theta = {final['theta']:+.6f}")
    return cli.run(work)


if __name__ == '__main__':
    main()
