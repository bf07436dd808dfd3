"""CAN drives, no ROS: protocol codecs (cia402, odrive) behind one drive interface, units, the bridge
core with its safety layers, and simulated controllers (sim/) for tests and motor_sim."""
