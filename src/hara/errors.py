"""The one exception type that means "the user gave hara bad input"."""


class HaraInputError(ValueError):
    """Bad input from the user: a file, a value or an option that hara cannot use.

    The message is one line that names the file (where there is one) and the problem.
    The command line prints it without a traceback and exits with status 2.
    """
