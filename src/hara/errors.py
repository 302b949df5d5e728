"""The one exception type that means "the user gave hara bad input"."""


class HaraInputError(ValueError):
    """Bad input from the user: a file, a value or an option that hara cannot use.

    The message is one line that names the file (where there is one) and the problem.
    The command line prints it without a traceback and exits with status 2.
    """


def library_message(error: BaseException, *, limit: int = 300) -> str:
    """A library's error message on one line (many span several), at most ``limit`` characters;
    the error's type where it has no message."""
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= limit else text[:limit - 3] + "..."
