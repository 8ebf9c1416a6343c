"""The project's exception classes.

Every error a user can cause derives from :class:`FapcodecError`; the command line turns
it into one line on stderr and exit code 2. Anything else is a bug and keeps its traceback.
"""

from collections.abc import Callable


class FapcodecError(Exception):
    """Base class of every error fapcodec reports to the user.

    ``options`` names the arguments of the library call the error concerns (``init_points``,
    ``fps``); a front end shows them by its own names (the CLI by its flags)."""

    def __init__(self, message: str, options: tuple[str, ...] = ()):
        super().__init__(message)
        self.message, self.options = message, tuple(options)

    def describe(self, option_name: Callable[[str], str] = str) -> str:
        """The one-line message, with the options it concerns named by ``option_name``."""
        if not self.options:
            return self.message
        return f"{self.message} ({', '.join(option_name(o) for o in self.options)})"

    def __str__(self) -> str:
        return self.describe()


class InputError(FapcodecError):
    """A file, option or parameter sequence given by the user is unusable."""


class ModelError(FapcodecError):
    """The head model's data is missing, malformed or inconsistent."""


class RenderError(FapcodecError):
    """No usable headless OpenGL context could be created."""


class BitstreamError(FapcodecError):
    """A bitstream is malformed, truncated, damaged or of an unsupported version."""
