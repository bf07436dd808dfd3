"""Offline analysis of recorded experiments and identification of the model parameters. No ROS.

- ``prediction``  batch reduced-model prediction from sampled joints
- ``experiment``  bag -> arrays; alignment, per-cycle displacement, pose errors, joint tracking
- ``analyze``     the comparison of one experiment;  ``report``  PNG plots and Markdown
- ``identify``    least-squares fit of m, j, m0, j0 and joint zero offsets
- ``synthetic``   experiment bags written from arrays (tests, simulations)
"""
from snakeboard_gaits.mechanics import PARAMETERS, make_model


def model_from_config(robot, **overrides):
    """Build the mechanics model a robot.yaml parameter dict describes.

    Parameters
    ----------
    robot : dict
        The ``ros__parameters`` of robot.yaml (``system`` and that system's parameters).
    **overrides
        Parameter values replacing those of ``robot``.

    Returns
    -------
    A mechanics model (see :func:`snakeboard_gaits.mechanics.make_model`).
    """
    system = robot.get('system', 'vis')
    if system not in PARAMETERS:
        raise ValueError(f'unknown system {system!r}; known: {sorted(PARAMETERS)}')
    values = {name: robot[name] for name in PARAMETERS[system] if name in robot}
    return make_model(system, **{**values, **overrides})
