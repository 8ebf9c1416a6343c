"""The project's exception classes.

Every error a user can cause derives from :class:`FapcodecError`; the command line turns
it into one line on stderr and exit code 2. Anything else is a bug and keeps its traceback.
"""


class FapcodecError(Exception):
    """Base class of every error fapcodec reports to the user."""


class InputError(FapcodecError):
    """A file, option or parameter sequence given by the user is unusable."""


class ModelError(FapcodecError):
    """The head model's data is missing, malformed or inconsistent."""


class RenderError(FapcodecError):
    """No usable headless OpenGL context could be created."""


class BitstreamError(FapcodecError):
    """A bitstream is malformed, truncated, damaged or of an unsupported version."""
