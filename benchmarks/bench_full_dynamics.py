"""Benchmark of the full (unreduced) dynamics and the twin. Prints numbers; asserts nothing.

    .venv/bin/python benchmarks/bench_full_dynamics.py [--repeats 3]

- One period of KD_VS_1 (m = R = H = j = 1) with the 5-coordinate Euler-Lagrange model, DOP853 at
  rtol = atol = 1e-9 and 1e-11: wall time, right-hand-side evaluations, final-pose error against the
  same model at 1e-13, and the reduced simulation's wall time and difference for comparison.
- One right-hand-side evaluation (EL terms + the KKT solve) in microseconds.
- The twin's cost per joint sample at 100 Hz and 500 Hz sampling (robot parameters, m0 = 1).
"""
import argparse
import time

import numpy as np

from snakeboard_gaits.gaits.base import SinusoidGait
from snakeboard_gaits.mechanics import make_model, simulate
from snakeboard_gaits.plant import Twin, vis_plant

PI = np.pi
KD_VS_1 = SinusoidGait([[PI / 4], [PI / 4]], [[-PI / 8], [PI / 8]], name='KD_VS_1')   # NOTES.md
PAPER = dict(m=1.0, j=1.0, R=1.0, H=1.0)
ROBOT_TWIN = dict(m=1.0, j=0.04, R=0.2, H=0.1, m0=1.0, j0=0.01)     # config/robot.yaml twin


def best_time(fn, repeats):
    """Shortest of ``repeats`` wall times of ``fn()`` [s] and its last result (the machine is shared)."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return min(times), result


def full_period(plant, tol):
    r0, rdot0, _ = KD_VS_1.evaluate(0.0)
    velocity = plant.base_velocity_from_rest(np.concatenate((np.zeros(3), r0)), rdot0)
    return plant.integrate(KD_VS_1.evaluate, (0.0, KD_VS_1.period), np.zeros(3), velocity,
                           rtol=tol, atol=tol)


def twin_cost(rate, seconds=1.0):
    gait = SinusoidGait([[0.6, 0.1], [0.4, -0.2]], [[0.2, 0.0], [-0.3, 0.1]], period=2.0)
    samples = [(t, *gait.evaluate(t)[:2]) for t in np.arange(0.0, seconds, 1.0 / rate)]
    twin = Twin(vis_plant(**ROBOT_TWIN), rate=120.0)
    start = time.perf_counter()
    for t, r, rdot in samples:
        twin.add_joint_sample(t, r, rdot)
    return (time.perf_counter() - start) / len(samples)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=3, help='runs per number (the best counts)')
    args = parser.parse_args()

    plant = vis_plant(**PAPER)
    reference = full_period(plant, 1e-13).y[:3, -1]
    print('one period of KD_VS_1 (m = R = H = j = 1), full EL model, DOP853:')
    for tol in (1e-9, 1e-11):
        wall, run = best_time(lambda: full_period(plant, tol), args.repeats)
        error = np.max(np.abs(run.y[:3, -1] - reference))
        print(f'  rtol = atol = {tol:.0e}: {wall * 1e3:8.1f} ms, {run.nfev:5d} rhs evaluations, '
              f'final-pose error vs 1e-13: {error:.1e}')
    wall, reduced = best_time(lambda: simulate(make_model('vis', **PAPER), KD_VS_1), args.repeats)
    print(f'  reduced simulate (default settings): {wall * 1e3:8.1f} ms, final pose differs from the '
          f'full model by {np.max(np.abs(np.asarray(reduced.final_pose) - reference)):.1e}')

    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    qdot = np.array([0.2, 0.1, -0.3, 0.5, 0.4])
    count = 2000
    wall, _ = best_time(lambda: [plant.base_acceleration(q, qdot, (1.0, -1.0)) for _ in range(count)],
                        args.repeats)
    print(f'one right-hand side (EL terms + KKT solve): {wall / count * 1e6:.1f} us')

    print('twin, cost per joint sample (robot parameters, m0 = 1, mocap 120 Hz):')
    for rate in (100.0, 500.0):
        cost = min(twin_cost(rate) for _ in range(args.repeats))
        print(f'  joint_states at {rate:5.0f} Hz: {cost * 1e3:6.2f} ms per sample '
              f'({cost * rate * 100:5.1f} % of one core)')


if __name__ == '__main__':
    main()
