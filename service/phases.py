"""The phases of a study in which a participant answers questionnaires, named once.

``pre_study`` forms come before the first trial, the ``per_trial`` sheets after each trial (in
the protocol's order), the ``post_study`` forms after the last trial. A pre- or post-study form
is answered once per participant; a per-trial sheet once per trial and respondent.
"""

from __future__ import annotations

from typing import Literal, get_args

Phase = Literal["pre_study", "per_trial", "post_study"]
PHASES: tuple[Phase, ...] = get_args(Phase)
FormPhase = Literal["pre_study", "post_study"]
"""The phases answered once per participant rather than once per trial."""
FORM_PHASES: tuple[FormPhase, ...] = get_args(FormPhase)
PER_TRIAL: Phase = "per_trial"
