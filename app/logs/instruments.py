"""What a recording says of its instruments: the dVRK's ``tool_type`` values
(``LARGE_NEEDLE_DRIVER:400006[..]``; 2.0 wrote ``LARGE_NEEDLE_DRIVER_400006``), and the notes
and warnings they call for, since baseplace models one instrument (app.kinematics)."""

from __future__ import annotations

import re

#: The instrument baseplace models (app.kinematics), by the model number tool_type gives.
MODELLED = "400006"


def model_number(name: str) -> str:
    """The model number in a ``tool_type`` value; "" when it names none."""
    m = re.search(r"(\d{6})", name)
    return m[1] if m else ""


def lines(arm: str, tools: list) -> tuple[list[str], list[str]]:
    """(notes, warnings) of the instruments an arm held, tools = [(from t [s], name)]: a
    warning for each instrument baseplace does not model, and for a change mid-recording."""
    names = list(dict.fromkeys(name for _, name in tools))
    notes = [f"{arm} arm: instrument{'s' * (len(names) > 1)} (tool_type) "
             + ", ".join(f"{name} from {t0:.1f} s" for t0, name in tools)]
    warnings = []
    other = [n for n in names if model_number(n) != MODELLED]
    if other:
        warnings.append(f"{arm} arm: the recording says it held {', '.join(other)} (tool_type); baseplace models "
                        f"the Classic large needle driver {MODELLED} only, so scores and replays describe that "
                        "instrument, not this one")
    if len(tools) > 1:
        warnings.append(f"{arm} arm: the instrument changes mid-recording (" + "; ".join(
            f"at {t0:.1f} s to {name}" for t0, name in tools[1:]) + "): --split-at-setup-change reads one segment "
                        "per instrument")
    return notes, warnings
