"""What a formula that does not parse is told: the position of a syntax error, or the unknown
signal and the signals the episode has (the point mass's, or a robot's own)."""

from __future__ import annotations

import re
from dataclasses import dataclass


@dataclass(frozen=True)
class Known:
    """The signals a formula may read: name -> unit, and whose they are (None: the point
    mass's)."""

    units: dict
    robot: str | None = None


def syntax_message(label: str, formula: str, error: Exception, known: Known) -> str:
    text = " ".join(str(error).split())
    found = re.search(r"(\d+):(\d+): Syntax ERROR, (.*?)( expecting .*)?$", text)
    if found:
        column = int(found.group(2))
        return (f"{label}: syntax error at position {column + 1} of {formula!r}: "
                f"{found.group(3)}")
    unknown = _unknown_signal(formula, known)
    if unknown is not None:
        return unknown_message(label, formula, *unknown, known)
    return f"{label}: cannot parse {formula!r}: {text}"


_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_KEYWORDS = {"always", "eventually", "until", "and", "or", "not", "implies", "iff", "xor",
             "abs", "sqrt", "exp", "pow", "true", "false", "G", "F", "U", "s", "ms", "us", "ns",
             "once", "historically", "since", "next", "prev", "rise", "fall", "precedes"}


def _unknown_signal(formula: str, known: Known) -> tuple[str, int] | None:
    for match in _WORD.finditer(formula):
        if match.group() not in known.units and match.group() not in _KEYWORDS:
            return match.group(), match.start()
    return None


def unknown_message(label: str, formula: str, word: str, position: int,
                     known: Known) -> str:
    whose = "signals" if known.robot is None else f"robot {known.robot}'s signals"
    return (f"{label}: unknown signal {word!r} at position {position + 1} of {formula!r}; "
            f"{whose}: {', '.join(known.units)}")
