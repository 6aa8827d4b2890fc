"""One "did you mean" for every error that names an unknown word."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


def did_you_mean(word: object, choices: Iterable[str], *also: str) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``choices`` to ``word``, else ``""``.

    ``also`` are other spellings of ``word`` to try when ``word`` itself has no close match
    (e.g. a task id typed without its namespace)."""
    options = list(choices)
    for candidate in (str(word), *also):
        close = difflib.get_close_matches(candidate, options, n=1)
        if close:
            return f" (did you mean {close[0]!r}?)"
    return ""
