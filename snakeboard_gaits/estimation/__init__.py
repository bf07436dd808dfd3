"""Estimation: the reduced-model pose estimator fed by measured joints, and its comparison with
motion capture. No ROS."""
from .comparison import ErrorStatistics, PoseComparison, PredictionHistory
from .estimator import CONFIRM, EstimatorState, ReducedEstimator, warm_up
from .screening import SampleBounds, SequenceGaps

__all__ = ['CONFIRM', 'ErrorStatistics', 'EstimatorState', 'PoseComparison', 'PredictionHistory',
           'ReducedEstimator', 'SampleBounds', 'SequenceGaps', 'warm_up']
