"""What the pipeline's stages report: one small event type, so that no caller parses labels.

``progress(Progress(task, stage, fraction))``: ``task`` is what is worked on (an arm, ``"pair"``
for the two-arm search, or a caller's own name such as ``"operator_a left"``), ``stage`` the
step within it (e.g. ``"fitting mlp"``), ``fraction`` the stage's own fraction in [0, 1]. A
stage ``"done"`` says the task finished.
"""

from __future__ import annotations

from dataclasses import dataclass

DONE = "done"


@dataclass(frozen=True)
class Progress:
    task: str
    stage: str
    fraction: float

    @property
    def label(self) -> str:
        """How a person reads it: ``"left: fitting mlp"``."""
        return f"{self.task}: {self.stage}"

    @property
    def done(self) -> bool:
        """Whether the task has finished (its stage is ``"done"``)."""
        return self.stage == DONE
