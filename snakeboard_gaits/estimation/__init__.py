"""Estimation: the reduced-model pose estimator fed by measured joints. No ROS."""
from .estimator import EstimatorState, ReducedEstimator

__all__ = ['EstimatorState', 'ReducedEstimator']
