"""The simulated flight controller: PX4-like inner loop, MAVLink endpoint, wire codec, link impairment."""
