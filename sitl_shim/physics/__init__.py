"""The simulated vehicle and world: pybullet physics, sensors, ground truth."""
