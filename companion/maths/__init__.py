"""Rotations (scalar-first quaternions, NED/FRD) and the vehicle model (allocation, thrust curve, drag)."""
