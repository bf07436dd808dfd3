"""snakeboard_gaits: gaits, reduced-model estimation and a CAN bridge for the variable inertia snakeboard.

Layers (a file's folder says what it may import):
- ``mechanics``  SE(2), the general mixed reduction, the VIS and OS models, gait simulation. No ROS.
- ``gaits``      gait curves in (phi1, phi2), the paper's gait library, classification, feasibility. No ROS.
- ``estimation`` the reduced-model pose estimator fed by measured joints. No ROS.
- ``drives``     CAN protocols (CiA 402, ODrive CANSimple), bridge core, simulated controllers. No ROS.
- ``nodes``      thin ROS 2 shells around the layers above.
- ``tools``      command-line programs.
"""

__version__ = '0.1.0'
