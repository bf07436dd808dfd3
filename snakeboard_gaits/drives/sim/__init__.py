"""Simulated motor controllers (CiA 402 drive, ODrive axis) with motor and belt dynamics."""
from snakeboard_gaits.drives.sim.controllers import FAULTS, SimControllers, SimRunner

__all__ = ['FAULTS', 'SimControllers', 'SimRunner']
