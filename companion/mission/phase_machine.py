"""The sequencer's plumbing: the current phase and when it began, the (re)send clock of the
phase's command, and the step's output (commands, STATUSTEXTs, events) that each phase handler
appends to. Pure: FC time in, descriptions out."""

from __future__ import annotations

import math
from typing import Any

from companion import types as T
from companion.mission.phase import Phase, SeqOutput
from companion.types import CommandLong, Event, StatusText


def _jsonable(v: float) -> float | None:
    return v if math.isfinite(v) else None


class PhaseMachine:
    """Phase, send clock and output of one step; the base of :class:`~companion.mission.sequencer.Sequencer`.

    Phase units (:mod:`~companion.mission.landing`, :mod:`~companion.mission.failsafe`) act through
    its public methods."""

    def __init__(self, retry_s: float):
        self.retry_s = float(retry_s)
        self.phase = Phase.WAIT_LINK
        self.phase_t0: float | None = None
        self._last_send: float | None = None  # FC time of the last (re)send in this phase
        self._next_send: float | None = None  # FC time the next (re)send is due (back-off)
        self._tries = 0
        self._warned: set[str] = set()
        self._out: SeqOutput | None = None

    def begin(self, now: float) -> SeqOutput:
        """A new step's (empty) output; the first step starts the first phase's clock."""
        out = self._out = SeqOutput(self.phase, [], [], [], None)
        if self.phase_t0 is None:
            self.phase_t0 = now
        return out

    def emit(self, now: float, kind: str, text: str, **data: Any) -> None:
        assert self._out is not None
        self._out.events.append(Event(now, kind, text, data))

    def warn_once(self, now: float, key: str, text: str, **data: Any) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.emit(now, "warning", text, **data)

    def status(self, severity: int, text: str) -> None:
        assert self._out is not None
        self._out.statustexts.append(StatusText(severity, text[:T.STATUSTEXT_MAX_CHARS]))

    def goto(self, now: float, phase: Phase, why: str = "") -> None:
        """Enter ``phase`` now: its clock and send clock restart; a ``phase`` event."""
        assert self._out is not None
        old = self.phase
        self.phase = phase
        self.phase_t0 = now
        self._last_send = None
        self._next_send = None
        self._tries = 0
        self._out.phase = phase
        self._out.entered = phase
        self.emit(now, "phase", f"{old.value} -> {phase.value}" + (f": {why}" if why else ""), phase=phase.value, prev=old.value)

    def send(self, now: float, cmd: CommandLong, next_in_s: float | None = None) -> None:
        """Send ``cmd``; the next (re)send is due after ``next_in_s`` (default: retry_s)."""
        assert self._out is not None
        self._out.commands.append(cmd)
        self._last_send = now
        self._next_send = now + (self.retry_s if next_in_s is None else next_in_s)
        self._tries += 1
        self.emit(now, "command", cmd.label, command=cmd.command, params=[_jsonable(p) for p in cmd.params],
                   attempt=self._tries)

    def due(self, now: float) -> bool:
        """The phase's command is due for a (re)send."""
        return self._next_send is None or now >= self._next_send

    @property
    def sent(self) -> bool:
        """The phase's command was sent at least once since the phase began."""
        return self._last_send is not None

    def stop_sending(self) -> None:
        """The phase's command took effect: no more sends until the next phase."""
        self._tries = -1

    @property
    def sending_stopped(self) -> bool:
        return self._tries < 0

    def fail(self, now: float, reason: str) -> None:
        """FAILED (terminal: the vehicle is on the ground)."""
        self.goto(now, Phase.FAILED, reason)
        self.status(T.MAV_SEVERITY_ERROR, f"companion: {reason}")
        self.emit(now, "failed", reason, reason=reason)
