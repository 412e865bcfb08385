# Companion settings that reproduce a PX4 without ESC telemetry against the shim: ESC_STATUS is
# not requested (interval -1), so none arrives. The companion detects that from what arrives
# (companion.modes.manager.EscMonitor) and flies on the command model (companion.estimation.wrench).
streams:
  esc_status_hz: 0
