"""External-wrench estimation and the kinematic (velocity) observer."""
