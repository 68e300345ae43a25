"""Requirements' formulas: parsed by rtamt, turned into a tree of our own, checked (signals
known, intervals whole physics steps inside the episode, units) before any episode runs."""

from __future__ import annotations

import contextlib
import functools
import io
import re
from dataclasses import dataclass
from decimal import Decimal
from fractions import Fraction

from harness.requirements.messages import Known, syntax_message, unknown_message

SIGNALS = {
    "t": "s", "px": "m", "py": "m", "vx": "m/s", "vy": "m/s", "dist": "m", "speed": "m/s",
    "ux": "m/s^2", "uy": "m/s^2", "unorm": "m/s^2", "a_max": "m/s^2",
    "wind_fx": "N", "wind_fy": "N", "air_vx": "m/s", "air_vy": "m/s",
}
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_LONGEST = 10**9  # s: an interval bound past this is longer than any episode can be
_UNITS = {"": Fraction(1), "s": Fraction(1), "ms": Fraction(1, 1000),
          "us": Fraction(1, 10**6), "ns": Fraction(1, 10**9)}


class RequirementError(ValueError):
    """A requirement that cannot be monitored: one line naming it and what is wrong where."""


# ---------------------------------------------------------------------------------------------
# The formula tree (plain frozen values: they pickle to campaign workers)


@dataclass(frozen=True)
class Signal:
    name: str


@dataclass(frozen=True)
class Const:
    value: float


@dataclass(frozen=True)
class Arith:
    """op in + - * / abs sqrt exp pow; args: one or two expressions."""

    op: str
    args: tuple


@dataclass(frozen=True)
class Compare:
    """op in < <= > >= == !=; the margin of `left op right`."""

    op: str
    left: object
    right: object


@dataclass(frozen=True)
class Logic:
    """op in not and or implies; args: one or two formulas."""

    op: str
    args: tuple


@dataclass(frozen=True)
class Temporal:
    """op in always eventually; the window [lo, hi] in samples (hi None: to the end)."""

    op: str
    lo: int
    hi: int | None
    arg: object


@dataclass(frozen=True)
class Until:
    lo: int
    hi: int | None
    left: object
    right: object


@dataclass(frozen=True)
class Compiled:
    """A requirement checked and ready to evaluate.

    Attributes:
      name, formula: as the user wrote them.
      root: the formula tree; timestep: the sampling period it was compiled for, s.
      lookahead: samples the formula reads beyond t = 0 (its horizon).
      warning: a units warning, or None.
    """

    name: str
    formula: str
    root: object
    timestep: float
    lookahead: int
    warning: str | None = None


@functools.lru_cache(maxsize=256)
def compile_requirement(name: str, formula: str, *, timestep: float, n_samples: int,
                        signals: tuple[tuple[str, str], ...] | None = None,
                        robot: str | None = None) -> Compiled:
    """Parse and check one requirement for episodes of `n_samples` physics samples.

    Args:
      signals: (name, unit) of every signal the episode has, in the order an unknown
        signal's message lists them; None: the point mass's (SIGNALS).
      robot: whose signals they are, for that message (None: the point mass's, said as
        before robots had signals of their own).

    Raises:
      RequirementError: a syntax error (with its position), an unknown signal, an operator
        outside always/eventually/until/and/or/not/->, an interval that is not whole physics
        steps or reaches beyond the episode.
    """
    label = f"requirement {name!r}"
    if not NAME.match(name):
        raise RequirementError(f"{label}: a name is letters, digits and _ (not starting with a "
                               f"digit)")
    if not formula.strip():
        raise RequirementError(f"{label}: the formula is empty")
    _refuse_stray_characters(label, formula)
    known = Known(dict(SIGNALS if signals is None else signals), robot)
    tree = _rtamt_tree(label, formula, known)
    root = _convert(tree, label, formula, timestep, known)
    _proposition(root, label, formula, "the formula")
    lookahead = _lookahead(root)
    duration = (n_samples - 1) * timestep
    if lookahead > n_samples - 1:
        raise RequirementError(f"{label}: its intervals reach {lookahead * timestep:g} s ahead, "
                               f"beyond the episode's {duration:g} s (steps x dt); shorten them "
                               f"or run longer")
    return Compiled(name=name, formula=formula, root=root, timestep=timestep,
                    lookahead=lookahead, warning=_units_warning(label, root, known.units))


def _rtamt_tree(label: str, formula: str, known: Known):
    import logging

    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for signal in known.units:
        spec.declare_var(signal, "float")
    spec.spec = formula
    # rtamt logs an undeclared variable as a warning before it fails: we name it ourselves.
    logger = logging.getLogger()
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        spec.parse()
    except Exception as error:  # rtamt raises its own exception types, and KeyError
        raise RequirementError(syntax_message(label, formula, error, known)) from None
    finally:
        logger.setLevel(level)
    return spec.ast.specs[0]


def _refuse_stray_characters(label: str, formula: str) -> None:
    """rtamt's lexer drops a character it has no token for (`?`, a stray quote) and parses the
    rest, another formula: each is refused here, by its position."""
    from antlr4 import InputStream
    from antlr4.error.ErrorListener import ErrorListener
    from rtamt.antlr.parser.stl.StlLexer import StlLexer

    found: list[int] = []

    class Stray(ErrorListener):
        def syntaxError(self, recognizer, offending, line, column, msg, e):
            found.append(recognizer._tokenStartCharIndex)

    with contextlib.redirect_stdout(io.StringIO()):  # antlr's version note, rtamt's own
        lexer = StlLexer(InputStream(formula))
    lexer.removeErrorListeners()
    lexer.addErrorListener(Stray())
    lexer.getAllTokens()
    if found:
        position = found[0]
        raise RequirementError(f"{label}: character {formula[position]!r} at position "
                               f"{position + 1} of {formula!r} is no part of a formula; "
                               f"accepted: signals, numbers, ( ) [ ], arithmetic + - * / abs "
                               f"sqrt exp pow, comparisons < <= > >= == !=, and, or, not, ->, "
                               f"always, eventually, until")


_PROPOSITIONS = (Compare, Logic, Temporal, Until)
_ACCEPTED = ("a requirement is a comparison of numbers (dist <= 1), or comparisons combined by "
             "and, or, not, ->, always, eventually, until")


def _proposition(node, label: str, formula: str, where: str) -> None:
    """Refuse a number where a truth value belongs (`dist`, `always (1)`), and a comparison
    where a number belongs (`dist <= 1 <= 2`), both of which rtamt parses."""
    if not isinstance(node, _PROPOSITIONS):
        raise RequirementError(f"{label}: {where} of {formula!r} is {_said(node)}, a number, "
                               f"not true or false; {_ACCEPTED}")
    if isinstance(node, Compare):
        for side in (node.left, node.right):
            _expression(side, label, formula)
        return
    children = (node.args if isinstance(node, Logic) else (node.arg,)
                if isinstance(node, Temporal) else (node.left, node.right))
    for child in children:
        _proposition(child, label, formula, "an operand")


def _expression(node, label: str, formula: str) -> None:
    if isinstance(node, _PROPOSITIONS):
        raise RequirementError(f"{label}: a comparison's side in {formula!r} is itself true or "
                               f"false ({_said(node)}), not a number: chained comparisons "
                               f"(a <= b <= c) are not accepted; write (a <= b) and (b <= c)")
    if isinstance(node, Arith):
        for arg in node.args:
            _expression(arg, label, formula)


def _said(node) -> str:
    if isinstance(node, Signal):
        return f"the signal {node.name!r}"
    if isinstance(node, Const):
        return f"the constant {node.value:g}"
    if isinstance(node, Arith):
        return f"an arithmetic expression ({node.op})"
    if isinstance(node, Compare):
        return f"a comparison ({node.op})"
    return f"a formula ({getattr(node, 'op', 'until')})"


_COMPARE = {"LESS": "<", "LEQ": "<=", "GREATER": ">", "GEQ": ">=", "EQUAL": "==", "NEQ": "!="}
_ARITH = {"Addition": "+", "Subtraction": "-", "Multiplication": "*", "Division": "/",
          "Abs": "abs", "Sqrt": "sqrt", "Exp": "exp", "Pow": "pow"}
_LOGIC = {"Neg": "not", "Conjunction": "and", "Disjunction": "or", "Implies": "implies"}


def _convert(node, label: str, formula: str, timestep: float, known: Known):
    kind = type(node).__name__
    children = list(node.children)

    def down(child):
        return _convert(child, label, formula, timestep, known)

    if kind == "Variable":
        if node.var not in known.units:
            position = re.search(rf"\b{re.escape(node.var)}\b", formula)
            raise RequirementError(unknown_message(label, formula, node.var,
                                                   position.start() if position else 0,
                                                   known))
        return Signal(node.var)
    if kind == "Constant":
        return Const(float(node.val))
    if kind in _ARITH:
        # rtamt 0.4's Addition node lists its operands twice: take the arity's worth.
        arity = 1 if kind in ("Abs", "Sqrt", "Exp") else 2
        return Arith(_ARITH[kind], tuple(down(c) for c in children[:arity]))
    if kind == "Predicate":
        return Compare(_COMPARE[node.operator.name], down(children[0]), down(children[1]))
    if kind in _LOGIC:
        return Logic(_LOGIC[kind], tuple(down(c) for c in children))
    if kind in ("Always", "Eventually"):
        return Temporal(kind.lower(), 0, None, down(children[0]))
    if kind in ("TimedAlways", "TimedEventually"):
        lo, hi = _window(node, label, timestep, formula)
        return Temporal(kind[5:].lower(), lo, hi, down(children[0]))
    if kind == "Until":
        return Until(0, None, down(children[0]), down(children[1]))
    if kind == "TimedUntil":
        lo, hi = _window(node, label, timestep, formula)
        return Until(lo, hi, down(children[0]), down(children[1]))
    raise RequirementError(f"{label}: {node.name!r} uses an operator the harness does not "
                           f"monitor; use always, eventually, until (each with or without "
                           f"[a,b] in seconds), and, or, not, ->, comparisons and arithmetic")


def _window(node, label: str, timestep: float, formula: str) -> tuple[int, int]:
    """[a, b] in seconds (rtamt's units when given) as whole physics samples."""
    out = []
    for bound, unit in ((node.begin, node.begin_unit), (node.end, node.end_unit)):
        seconds = Fraction(bound) * _UNITS.get(unit or "", Fraction(1))
        if seconds > _LONGEST:  # 1e308 s: a float's infinity in samples, no episode's length
            said = Decimal(seconds.numerator) / Decimal(seconds.denominator)
            raise RequirementError(f"{label}: interval end {said:.3g} s in "
                                   f"{formula!r} is longer than any episode (at most "
                                   f"{_LONGEST:g} s is accepted, and the episode's length "
                                   f"holds)")
        samples = float(seconds) / timestep
        if abs(samples - round(samples)) > 1e-9 * max(1.0, samples):
            raise RequirementError(f"{label}: interval end {float(seconds):g} s in "
                                   f"{node.name!r} is not a whole number of physics steps of "
                                   f"{timestep:g} s")
        out.append(int(round(samples)))
    if out[0] < 0:
        raise RequirementError(f"{label}: interval [{out[0] * timestep:g}, "
                               f"{out[1] * timestep:g}] in {node.name!r} starts before t: "
                               f"future operators look ahead, 0 <= a <= b")
    if out[0] > out[1]:
        raise RequirementError(f"{label}: interval [{out[0] * timestep:g}, "
                               f"{out[1] * timestep:g}] in {node.name!r} is empty (a > b)")
    return out[0], out[1]


def _lookahead(node) -> int:
    if isinstance(node, (Signal, Const)):
        return 0
    if isinstance(node, Arith | Logic):
        return max(_lookahead(a) for a in node.args)
    if isinstance(node, Compare):
        return max(_lookahead(node.left), _lookahead(node.right))
    if isinstance(node, Temporal):
        return (node.hi or node.lo) + _lookahead(node.arg)
    return (node.hi or node.lo) + max(_lookahead(node.left), _lookahead(node.right))


def _unit(node, signals: dict) -> str | None:
    """The unit of an expression (None: a bare number, which takes its neighbour's)."""
    if isinstance(node, Signal):
        return signals[node.name]
    if isinstance(node, Const):
        return None
    units = [_unit(a, signals) for a in node.args]
    if node.op in ("+", "-"):
        known = {u for u in units if u is not None}
        return known.pop() if len(known) == 1 else ("mixed" if known else None)
    if node.op == "abs":
        return units[0]
    known = [u for u in units if u is not None]
    if not known:
        return None
    if node.op in ("*", "/") and len(known) == 1:
        return known[0]
    return f"{node.op}({', '.join(known)})"


def _margins(node, signals: dict) -> set[str]:
    """The units of the margins a formula's min/max compare."""
    if isinstance(node, Compare):
        units = {u for u in (_unit(node.left, signals), _unit(node.right, signals))
                 if u is not None}
        return {units.pop() if len(units) == 1 else "mixed"} if units else set()
    if isinstance(node, Logic):
        return set().union(*(_margins(a, signals) for a in node.args))
    if isinstance(node, Temporal):
        return _margins(node.arg, signals)
    return _margins(node.left, signals) | _margins(node.right, signals)


def _units_warning(label: str, root, signals: dict) -> str | None:
    units = sorted(_margins(root, signals))
    if len(units) > 1:
        # The example in the formula's own units (it said m and m/s whatever they were).
        return (f"{label} combines margins in {', '.join(units)}: its robustness compares them "
                f"as plain numbers (1 {units[0]} counts as 1 {units[1]})")
    return None



def drawable(node, walls: tuple[str, str] = ("px", "py")) -> list[tuple[str, float]]:
    """What a 2-D view can draw of a formula: ("ball", r) for `dist <= r` (or `<`), and
    (walls[i], c) for the position signal walls[i] against a number (a wall); walls are the
    robot's position signals (the point mass's px, py; another robot's state names)."""
    if isinstance(node, Compare):
        sides = (node.left, node.right)
        names = [s.name for s in sides if isinstance(s, Signal)]
        numbers = [s.value for s in sides if isinstance(s, Const)]
        if len(names) == 1 and len(numbers) == 1:
            if names[0] == "dist" and node.op in ("<", "<=") and isinstance(node.left, Signal):
                return [("ball", numbers[0])]
            if names[0] in walls:
                return [(names[0], numbers[0])]
        return []
    children = (node.args if isinstance(node, Logic) else (node.arg,)
                if isinstance(node, Temporal) else (node.left, node.right)
                if isinstance(node, Until) else ())
    return [found for child in children for found in drawable(child, walls)]
