"""The command line's error boundary: an exception -> one line for the user and the exit
status (2: the user can fix it; 70, ``EX_SOFTWARE``: a defect, its traceback kept in a file)."""

from __future__ import annotations

import time
import traceback

from pydantic import ValidationError

from rsg.paths import user_home
from sim.files import atomic_path


class UserError(Exception):
    """A failure the user can act on that is not a bad value or file: the base of the
    upper layers' own errors (``perception.errors.PerceptionError``: a model that cannot
    answer)."""


USER_ERRORS = (ValueError, OSError, KeyError, UserError, MemoryError)
USAGE, SOFTWARE = 2, 70
MAX_MESSAGE_CHARS = 1000  # of an error's text: a 100 kB command is not echoed back
MAX_LISTED = 3  # validation errors named in the one line


def one_line(err: BaseException) -> str:
    """The error's text on one line, at most ``MAX_MESSAGE_CHARS`` long: a pydantic error as
    ``field: message`` for its first ``MAX_LISTED`` errors, a KeyError's key unquoted."""
    if isinstance(err, ValidationError):
        problems = [f"{'.'.join(map(str, e['loc'])) or 'value'}: {e['msg']}"
                    for e in err.errors(include_url=False)]
        more = len(problems) - MAX_LISTED
        text = f"{err.title}: " + "; ".join(problems[:MAX_LISTED])
        text += f" (and {more} more)" if more > 0 else ""
    elif isinstance(err, KeyError) and err.args:
        text = str(err.args[0])
    elif isinstance(err, MemoryError):
        text = f"not enough memory for this request ({err or 'too large'})"
    else:
        text = str(err) or type(err).__name__
    text = " ".join(text.split())
    return text if len(text) <= MAX_MESSAGE_CHARS else text[: MAX_MESSAGE_CHARS - 3] + "..."


def report(err: Exception) -> tuple[str, int]:
    """(one line, exit status) for ``err``; a defect's traceback is written to the user data
    folder's ``crash/`` and the line says where."""
    if isinstance(err, USER_ERRORS):
        return one_line(err), USAGE
    path = user_home() / "crash" / f"{time.strftime('%Y%m%d-%H%M%S')}-{type(err).__name__}.txt"
    try:
        with atomic_path(path) as tmp:
            tmp.write_text("".join(traceback.format_exception(err)))
        where = f"details in {path}"
    except OSError as write_err:
        where = f"the details could not be written ({one_line(write_err)})"
    return f"internal error, {type(err).__name__}: {one_line(err)}; {where}", SOFTWARE
