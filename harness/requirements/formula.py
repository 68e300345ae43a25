"""Requirements' formulas: parsed by rtamt, turned into a tree of our own, checked (signals
known, intervals whole physics steps inside the episode, units) before any episode runs."""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from fractions import Fraction

SIGNALS = {
    "t": "s", "px": "m", "py": "m", "vx": "m/s", "vy": "m/s", "dist": "m", "speed": "m/s",
    "ux": "m/s^2", "uy": "m/s^2", "unorm": "m/s^2", "a_max": "m/s^2",
    "wind_fx": "N", "wind_fy": "N", "air_vx": "m/s", "air_vy": "m/s",
}
NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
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
def compile_requirement(name: str, formula: str, *, timestep: float,
                        n_samples: int) -> Compiled:
    """Parse and check one requirement for episodes of `n_samples` physics samples.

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
    tree = _rtamt_tree(label, formula)
    root = _convert(tree, label, formula, timestep)
    lookahead = _lookahead(root)
    duration = (n_samples - 1) * timestep
    if lookahead > n_samples - 1:
        raise RequirementError(f"{label}: its intervals reach {lookahead * timestep:g} s ahead, "
                               f"beyond the episode's {duration:g} s (steps x dt); shorten them "
                               f"or run longer")
    return Compiled(name=name, formula=formula, root=root, timestep=timestep,
                    lookahead=lookahead, warning=_units_warning(label, root))


def _rtamt_tree(label: str, formula: str):
    import logging

    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    for signal in SIGNALS:
        spec.declare_var(signal, "float")
    spec.spec = formula
    # rtamt logs an undeclared variable as a warning before it fails: we name it ourselves.
    logger = logging.getLogger()
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        spec.parse()
    except Exception as error:  # rtamt raises its own exception types, and KeyError
        raise RequirementError(_syntax_message(label, formula, error)) from None
    finally:
        logger.setLevel(level)
    return spec.ast.specs[0]


def _syntax_message(label: str, formula: str, error: Exception) -> str:
    text = " ".join(str(error).split())
    found = re.search(r"(\d+):(\d+): Syntax ERROR, (.*?)( expecting .*)?$", text)
    if found:
        column = int(found.group(2))
        return (f"{label}: syntax error at position {column + 1} of {formula!r}: "
                f"{found.group(3)}")
    unknown = _unknown_signal(formula)
    if unknown is not None:
        return _unknown_message(label, formula, *unknown)
    return f"{label}: cannot parse {formula!r}: {text}"


_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_KEYWORDS = {"always", "eventually", "until", "and", "or", "not", "implies", "iff", "xor",
             "abs", "sqrt", "exp", "pow", "true", "false", "G", "F", "U", "s", "ms", "us", "ns",
             "once", "historically", "since", "next", "prev", "rise", "fall", "precedes"}


def _unknown_signal(formula: str) -> tuple[str, int] | None:
    for match in _WORD.finditer(formula):
        if match.group() not in SIGNALS and match.group() not in _KEYWORDS:
            return match.group(), match.start()
    return None


def _unknown_message(label: str, formula: str, word: str, position: int) -> str:
    return (f"{label}: unknown signal {word!r} at position {position + 1} of {formula!r}; "
            f"signals: {', '.join(SIGNALS)}")


_COMPARE = {"LESS": "<", "LEQ": "<=", "GREATER": ">", "GEQ": ">=", "EQUAL": "==", "NEQ": "!="}
_ARITH = {"Addition": "+", "Subtraction": "-", "Multiplication": "*", "Division": "/",
          "Abs": "abs", "Sqrt": "sqrt", "Exp": "exp", "Pow": "pow"}
_LOGIC = {"Neg": "not", "Conjunction": "and", "Disjunction": "or", "Implies": "implies"}


def _convert(node, label: str, formula: str, timestep: float):
    kind = type(node).__name__
    children = list(node.children)

    def down(child):
        return _convert(child, label, formula, timestep)

    if kind == "Variable":
        if node.var not in SIGNALS:
            position = re.search(rf"\b{re.escape(node.var)}\b", formula)
            raise RequirementError(_unknown_message(label, formula, node.var,
                                                    position.start() if position else 0))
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
        lo, hi = _window(node, label, timestep)
        return Temporal(kind[5:].lower(), lo, hi, down(children[0]))
    if kind == "Until":
        return Until(0, None, down(children[0]), down(children[1]))
    if kind == "TimedUntil":
        lo, hi = _window(node, label, timestep)
        return Until(lo, hi, down(children[0]), down(children[1]))
    raise RequirementError(f"{label}: {node.name!r} uses an operator the harness does not "
                           f"monitor; use always, eventually, until (each with or without "
                           f"[a,b] in seconds), and, or, not, ->, comparisons and arithmetic")


def _window(node, label: str, timestep: float) -> tuple[int, int]:
    """[a, b] in seconds (rtamt's units when given) as whole physics samples."""
    out = []
    for bound, unit in ((node.begin, node.begin_unit), (node.end, node.end_unit)):
        seconds = Fraction(bound) * _UNITS.get(unit or "", Fraction(1))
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


def _unit(node) -> str | None:
    """The unit of an expression (None: a bare number, which takes its neighbour's)."""
    if isinstance(node, Signal):
        return SIGNALS[node.name]
    if isinstance(node, Const):
        return None
    units = [_unit(a) for a in node.args]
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


def _margins(node) -> set[str]:
    """The units of the margins a formula's min/max compare."""
    if isinstance(node, Compare):
        units = {u for u in (_unit(node.left), _unit(node.right)) if u is not None}
        return {units.pop() if len(units) == 1 else "mixed"} if units else set()
    if isinstance(node, Logic):
        return set().union(*(_margins(a) for a in node.args))
    if isinstance(node, Temporal):
        return _margins(node.arg)
    return _margins(node.left) | _margins(node.right)


def _units_warning(label: str, root) -> str | None:
    units = sorted(_margins(root))
    if len(units) > 1:
        return (f"{label} combines margins in {', '.join(units)}: its robustness compares them "
                f"as plain numbers (1 m counts as 1 m/s)")
    return None



def drawable(node) -> list[tuple[str, float]]:
    """What a 2-D view can draw of a formula: ("ball", r) for `dist <= r` (or `<`), ("px", c)
    and ("py", c) for a position against a number (a wall)."""
    if isinstance(node, Compare):
        sides = (node.left, node.right)
        names = [s.name for s in sides if isinstance(s, Signal)]
        numbers = [s.value for s in sides if isinstance(s, Const)]
        if len(names) == 1 and len(numbers) == 1:
            if names[0] == "dist" and node.op in ("<", "<=") and isinstance(node.left, Signal):
                return [("ball", numbers[0])]
            if names[0] in ("px", "py"):
                return [(names[0], numbers[0])]
        return []
    children = (node.args if isinstance(node, Logic) else (node.arg,)
                if isinstance(node, Temporal) else (node.left, node.right)
                if isinstance(node, Until) else ())
    return [found for child in children for found in drawable(child)]
