"""MAVLink side of the companion: codec, UDP link, telemetry store, run logs."""
