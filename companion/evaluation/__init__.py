"""Simulation runs, reports, sweeps and figures: the only part of companion that uses sitl_shim."""
