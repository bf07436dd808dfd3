"""Benchmark of the motion planner over gait cycles. Prints numbers; asserts nothing.

    .venv/bin/python benchmarks/bench_planner.py [--goals 20]

Per goal (random within 1 m, any heading, robot.yaml's board): the first plan (no warm start: the
generic solver starts) and a re-plan (the closed loop's case: from the pose after the first cycle,
0.5 % off, with the previous cycle's parameters as the warm start), and the cycle counts. Then the
closed loop on the mismatched twin for a few goals: time per cycle spent re-planning and re-identifying.
"""
import argparse
import time

import numpy as np

from snakeboard_gaits.analysis.closed_loop import drive_to_goal
from snakeboard_gaits.config import load_parameters, model_from_parameters
from snakeboard_gaits.gaits.feasibility import Limits
from snakeboard_gaits.mechanics.se2 import compose
from snakeboard_gaits.plant import vis_plant
from snakeboard_gaits.plant.twin import Twin
from snakeboard_gaits.planning.cycles import CycleMap, RestToRestFamily
from snakeboard_gaits.planning.planner import plan

INERTIAL = ('m', 'j', 'R', 'H', 'm0', 'j0')


def percentiles(values):
    values = np.asarray(values) * 1e3
    return f'median {np.median(values):6.0f} ms  p90 {np.percentile(values, 90):6.0f} ms  max {values.max():6.0f} ms'


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--goals', type=int, default=20)
    parser.add_argument('--closed-loop-goals', type=int, default=3)
    args = parser.parse_args()
    params = load_parameters()
    family = RestToRestFamily()
    limits = Limits.from_parameters(params)
    cycle_map = CycleMap(model_from_parameters(params), family, limits)
    rng = np.random.default_rng(1)
    first, replan, counts = [], [], []
    plan(cycle_map, (0, 0, 0), (0.1, 0, 0))                         # warm-up (numba)
    for _ in range(args.goals):
        distance, bearing, heading = rng.uniform(0.05, 1.0), rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)
        goal = np.array([distance * np.cos(bearing), distance * np.sin(bearing), heading])
        planned = plan(cycle_map, (0, 0, 0), goal)
        first.append(planned.planning_time)
        counts.append(len(planned.cycles))
        after = compose(planned.cycles[0].predicted, (0.005 * distance, -0.003 * distance, 0.005))
        again = plan(cycle_map, after, goal, warm=planned.cycles[0].cycle.params)
        replan.append(again.planning_time)
    print(f'{args.goals} goals within 1 m, any heading (cycles of {family.period:g} s): cycles per plan '
          f'{min(counts)}..{max(counts)} (median {np.median(counts):.0f})')
    print(f'  first plan: {percentiles(first)}')
    print(f'  re-plan   : {percentiles(replan)}')
    model_params = {k: params[k] for k in INERTIAL}
    twin_params = {k: params[f'twin.{k}'] for k in INERTIAL}
    print('closed loop vs open loop on the mismatched twin (mocap noise on), the same goals:')
    for _ in range(args.closed_loop_goals):
        distance, bearing, heading = rng.uniform(0.1, 0.5), rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)
        goal = np.array([distance * np.cos(bearing), distance * np.sin(bearing), heading])
        for closed in (True, False):
            twin = Twin(vis_plant(**twin_params), rate=params['twin.mocap.rate'],
                        position_noise=params['twin.mocap.position_noise'],
                        angle_noise=params['twin.mocap.angle_noise'])
            began = time.perf_counter()
            run = drive_to_goal(model_params, limits, family, twin, goal, closed_loop=closed)
            wall = time.perf_counter() - began
            error = run.error(run.true_final)
            line = (f'  {"closed" if closed else "open  "} {np.round(goal, 3).tolist()}: {len(run.cycles)} cycles, '
                    f'reached {run.reached}, error {error[0] * 1e3:7.2f} mm / {error[1] * 1e3:6.2f} mrad, '
                    f'still rolling {run.cycles[-1].speed * 1e3:5.1f} mm/s; wall {wall:.1f} s for '
                    f'{len(run.cycles) * family.period:.0f} s of motion')
            if closed:
                line += f'; re-plans {percentiles([c.planning_time for c in run.cycles[1:]] or [0])}'
            print(line)

if __name__ == '__main__':
    main()
