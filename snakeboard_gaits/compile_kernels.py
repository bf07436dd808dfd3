"""Compile every numba kernel of the package into numba's cache, once, at install time.

``python -m snakeboard_gaits.compile_kernels`` (scripts/setup runs it). Without it the first process
that needs a kernel compiles it: plant_sim's stepper alone holds its start-up for 24 s on a 2-core
machine, minutes when the other nodes start beside it.
"""
import argparse

import numpy as np

from snakeboard_gaits import estimation, plant
from snakeboard_gaits.config import config_path, load_parameters, model_from_parameters


def main(argv=None):
    argparse.ArgumentParser(prog='python -m snakeboard_gaits.compile_kernels',
                            description=__doc__.splitlines()[0]).parse_args(argv)
    model = model_from_parameters(load_parameters(config_path('robot.yaml')))
    model.closed_form(np.zeros((1, 2)))
    model.closed_form_scalar(0.0, 0.0)
    model.closed_form_height(np.zeros((1, 2)))
    estimation.warm_up(model)
    plant.warm_up()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
