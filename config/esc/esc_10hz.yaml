# Companion settings that reproduce slow (UART-class, 10 Hz) ESC telemetry against the shim.
streams:
  esc_status_hz: 10
