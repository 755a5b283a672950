"""Exceptions shared by the pipeline's stages, in a module that imports nothing, so that a
light child process (app.mlp's training) can raise them without loading the rest."""


class Cancelled(Exception):
    """Raised by a scoring or optimisation loop when its cancel callback returned True."""
