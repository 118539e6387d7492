"""The error type for bad user input.

Every problem with what a user gives cablequad (a scenario file, a value on the command line) is reported as a
:class:`CablequadInputError` whose ``str()`` is one complete line, ``<where>: <what is wrong>``, for example::

    scenario.cable.link_masses[2]: must be > 0, got -0.1

The command-line interface prints it after a ``cablequad: `` prefix; library callers can catch it and show it
as is. Anything else that escapes cablequad is a bug, not an input error.
"""

from __future__ import annotations


class CablequadInputError(Exception):
    """Bad user input; ``str(e)`` is the complete one-line message (without the ``cablequad: `` prefix).

    Attributes
    ----------
    args : tuple
        ``(message,)``, the message one line ``<where>: <what is wrong>``.
    """


class ScenarioError(CablequadInputError):
    """A scenario that cannot be read or does not validate.

    Parameters
    ----------
    field : str
        Where the problem is: ``scenario`` for the file as a whole, otherwise the dotted path of the field from
        ``scenario`` with list indices in brackets, e.g. ``scenario.initial.link_directions[0]``.
    reason : str
        What is wrong, e.g. ``must be > 0, got -0.1``; line breaks are joined into one line.

    Attributes
    ----------
    field : str
        As given.
    reason : str
        The one-line reason.
    """

    #: The file the input came from, or None; set by :func:`cablequad.schema.input_error`.
    source: object

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = " ".join(reason.splitlines())  # one line, whatever the underlying library wrote
        super().__init__(f"{field}: {self.reason}")


def exception_line(exc: BaseException) -> str:
    """``<ExceptionType>: <message>`` on one line (whitespace runs, newlines included, become one space): how an
    exception raised by a user's code is quoted in an error line or a run's message.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    str
        Its type's name and message, one line.
    """
    return " ".join(f"{type(exc).__name__}: {exc}".split())

