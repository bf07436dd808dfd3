"""Gaits: closed curves in (phi1, phi2) with exact derivatives, the paper's library, classification
and feasibility. No ROS."""
from .base import Gait, RetimedGait, ScaledGait, SinusoidGait
from .expression import ExpressionError, ExpressionGait, parse_expression
from .families import PathGait, PolygonGait, ZeroAreaGait, rectangle
from .kinematic import NoNullDirectionError, kinematic_gait, null_directions
from .library import UnknownGaitError, gait_names, get_gait, get_spec, load_library

__all__ = ['Gait', 'RetimedGait', 'ScaledGait', 'SinusoidGait', 'ExpressionError', 'ExpressionGait',
           'parse_expression', 'PathGait', 'PolygonGait', 'ZeroAreaGait', 'rectangle',
           'NoNullDirectionError', 'kinematic_gait', 'null_directions', 'UnknownGaitError',
           'gait_names', 'get_gait', 'get_spec', 'load_library']
