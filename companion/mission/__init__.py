"""Mission sequencing on the FC (arm, takeoff, OFFBOARD, land), the path reference and the telemetry watchdog."""
