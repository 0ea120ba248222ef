"""The exceptions rbot raises on bad input.  Tracking loss is never an exception."""


class RbotError(Exception):
    """Base class of every error rbot raises on purpose."""


class InputError(RbotError, ValueError):
    """An argument has the wrong type, shape, dtype, unit or value; the message says how to fix it."""


class MeshError(InputError):
    """A mesh file is missing, unreadable, empty, non-finite or in an implausible unit."""


class TemplateFileError(RbotError):
    """A template file is missing, truncated, corrupted or was made for another mesh or configuration."""


class DatasetError(RbotError):
    """A dataset file (poses, camera, frames) is missing or malformed; the message names file and line."""


class RenderError(RbotError):
    """Off-screen rendering is unavailable (no OSMesa, no pyrender) or failed."""
