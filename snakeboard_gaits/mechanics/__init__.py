"""Mechanics: SE(2), the general mixed reduction, the VIS and OS models, gait simulation. No ROS."""
from .models import OS, PARAMETERS, SYSTEMS, VIS, make_model
from .reduction import SINGULAR_MARGIN, MixedSystem, ModelPoint, SingularConfigurationError
from .simulate import ConvergenceError, SimulationResult, simulate

__all__ = ['OS', 'PARAMETERS', 'SYSTEMS', 'VIS', 'make_model', 'SINGULAR_MARGIN', 'MixedSystem',
           'ModelPoint', 'SingularConfigurationError', 'ConvergenceError', 'SimulationResult',
           'simulate']
