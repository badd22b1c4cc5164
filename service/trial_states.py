"""The trial state machine.

scheduled -> armed -> running -> completed | aborted -> awaiting_response -> responded

Arming may be undone (disarm) and an armed trial may be aborted before it starts. A completed
trial goes straight on to awaiting its questionnaire; an aborted one waits only when the
experimenter asks for the participant's rating anyway. An aborted trial never runs again itself:
:func:`service.trials.rerun` adds a new trial with its conditions, so the record keeps both.
Anything else is illegal and the API answers 409 with the current state, so two browser tabs
can never drive one trial into nonsense.
"""

from __future__ import annotations

from dataclasses import dataclass

from service.db.models import TrialState as S


@dataclass(frozen=True)
class Transition:
    sources: frozenset[S]
    target: S


TRANSITIONS: dict[str, Transition] = {
    "arm": Transition(frozenset({S.scheduled}), S.armed),
    "disarm": Transition(frozenset({S.armed}), S.scheduled),
    "start": Transition(frozenset({S.armed}), S.running),
    "complete": Transition(frozenset({S.running}), S.completed),
    "abort": Transition(frozenset({S.armed, S.running}), S.aborted),
    "request_response": Transition(frozenset({S.completed, S.aborted}), S.awaiting_response),
    "respond": Transition(frozenset({S.awaiting_response}), S.responded),
}
ACTIVE_STATES = frozenset({S.armed, S.running})
STATE_LABELS: dict[str, str] = {
    S.scheduled: "Scheduled",
    S.armed: "Armed",
    S.running: "Running",
    S.completed: "Completed",
    S.aborted: "Aborted",
    S.awaiting_response: "Waiting for the questionnaire",
    S.responded: "Answered",
}
"""What the console calls each state (one set of words for the runner and the study page)."""


class IllegalTransition(Exception):
    """A move the state machine does not allow from the trial's current state."""

    def __init__(self, action: str, state: str) -> None:
        allowed = sorted(s.value for s in TRANSITIONS[action].sources)
        super().__init__(f"cannot {action.replace('_', ' ')} a trial that is {state}")
        self.action = action
        self.state = state
        self.allowed_from = allowed


def next_state(action: str, state: str) -> S:
    """The state after ``action`` from ``state``; raises :class:`IllegalTransition`."""
    if action not in TRANSITIONS:
        raise KeyError(action)
    transition = TRANSITIONS[action]
    if S(state) not in transition.sources:
        raise IllegalTransition(action, state)
    return transition.target
