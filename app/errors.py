"""Exceptions shared by the pipeline's stages, in a module that imports nothing, so that a
light child process (app.mlp's training) can raise them without loading the rest."""


class Cancelled(Exception):
    """Raised by a scoring or optimisation loop when its cancel callback returned True."""


def is_input_error(exc: BaseException) -> bool:
    """Whether ``exc`` is a user's mistake, already worded for them: a ValueError that
    baseplace's own code raised on purpose (its innermost frame is in the app package), such
    as "alpha must be in [0, 1]". A ValueError from inside numpy or scipy is a bug of ours."""
    if not isinstance(exc, ValueError):
        return False
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    return tb.tb_frame.f_globals.get("__name__", "").split(".")[0] == "app"

