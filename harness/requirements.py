"""Requirements over time: signal temporal logic (STL) formulas over an episode's signals, each
judged by its robustness (a signed margin in the signal's units: >= 0 when it holds).

A formula is parsed once by rtamt (a maintained STL monitoring library: its grammar, its error
positions), turned into a small tree of our own and checked before any episode runs: signals
known, intervals whole physics steps and inside the episode. Each episode is then evaluated
with vectorised numpy (scipy.ndimage's sliding min/max for bounded `always`/`eventually`, a
compiled loop for `until`): rtamt's own interpreter costs 30-70 ms for one 5 101-sample trace
(7 s for a bounded `until`), against ~2 ms allowed. rtamt stays the reference the tests hold
this evaluator to, operator by operator.

Semantics (discrete time, rtamt's): at sample t, `x <= c` has margin c - x (`<` the same),
`x >= c` x - c, `==` -|x - c|, `!=` |x - c|; `not` negates, `and` is min, `or` max, `a -> b`
is max(-a, b); `always[a,b] f` is the min of f over samples t+a .. t+b, `eventually` the max,
windows cut at the end of the trace (an empty one is +inf for always, -inf for eventually);
`f until[a,b] g` is the max over i in t+a .. t+b of min(g(i), min of f over t .. i-1). An
operator without an interval covers t .. the end. The robustness of the episode is the value
at t = 0.

Signals are sampled at physics rate (t = 0, h, .., steps * dt): the norm bound and keep-outs
are claims about every physics step, and delay, latency and lag change the actuator between
controller calls, which control-rate samples would miss.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from numba import njit
from scipy.ndimage import maximum_filter1d, minimum_filter1d

# name -> unit; the README lists them.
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


# ---------------------------------------------------------------------------------------------
# Parsing (rtamt) and checking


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
        return Arith(_ARITH[kind], tuple(down(c) for c in children))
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


# ---------------------------------------------------------------------------------------------
# Evaluation


def evaluate(compiled: Compiled, signals: dict[str, np.ndarray], *,
             everywhere: bool = True) -> np.ndarray:
    """The robustness trace (n,) of the formula at every sample; [0] is the episode's.

    With everywhere=False only [0] is computed exactly (what a metric needs): each node is
    evaluated on the samples its parents read, which keeps a bounded `until` at O(window)
    instead of O(n x window).
    """
    n = len(signals["t"])
    with np.errstate(all="ignore"):  # sqrt of a negative, 0/0: NaN robustness, never a crash
        return _trace(compiled.root, signals, 0, n - 1 if everywhere else 0)


def robustness(compiled: Compiled, signals: dict[str, np.ndarray]) -> float:
    return float(evaluate(compiled, signals, everywhere=False)[0])


def _trace(node, s: dict[str, np.ndarray], first: int, last: int) -> np.ndarray:
    """(n,) the node's robustness, exact on samples first .. last (what its parents read)."""
    n = len(s["t"])
    if isinstance(node, Signal):
        return s[node.name]
    if isinstance(node, Const):
        return np.full(n, node.value)
    if isinstance(node, Arith):
        args = [_trace(a, s, first, last) for a in node.args]
        return _ARITH_FUNCTIONS[node.op](*args)
    if isinstance(node, Compare):
        left, right = _trace(node.left, s, first, last), _trace(node.right, s, first, last)
        if node.op in ("<", "<="):
            return right - left
        if node.op in (">", ">="):
            return left - right
        return -np.abs(left - right) if node.op == "==" else np.abs(left - right)
    if isinstance(node, Logic):
        args = [_trace(a, s, first, last) for a in node.args]
        if node.op == "not":
            return -args[0]
        if node.op == "and":
            return np.minimum(args[0], args[1])
        if node.op == "or":
            return np.maximum(args[0], args[1])
        return np.maximum(-args[0], args[1])
    reach = n - 1 if node.hi is None else min(n - 1, last + node.hi)
    if isinstance(node, Temporal):
        return _window_extreme(_trace(node.arg, s, first + node.lo, reach), node.lo, node.hi,
                               minimum=node.op == "always")
    return _until(_trace(node.left, s, first, reach), _trace(node.right, s, first, reach),
                  node.lo, -1 if node.hi is None else node.hi, first, last)


_ARITH_FUNCTIONS = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide,
                    "abs": np.abs, "sqrt": np.sqrt, "exp": np.exp, "pow": np.power}


def _window_extreme(x: np.ndarray, lo: int, hi: int | None, *, minimum: bool) -> np.ndarray:
    """out[t] = min (or max) of x[t+lo .. t+hi] cut at the end; +inf (-inf) when empty."""
    n = len(x)
    empty = np.inf if minimum else -np.inf
    out = np.full(n, empty)
    if lo >= n:
        return out
    if hi is None:  # to the end: a cumulative extreme from the back
        accumulate = np.minimum.accumulate if minimum else np.maximum.accumulate
        tail = accumulate(x[::-1])[::-1]
    else:
        size = hi - lo + 1
        # The filter's window is centred: pad the end with the empty value and shift it by
        # origin -(size // 2), so that out[i] covers x[i .. i + size - 1] (odd and even sizes).
        padded = np.concatenate([x, np.full(size, empty)])
        extreme = minimum_filter1d if minimum else maximum_filter1d
        tail = extreme(padded, size, mode="nearest", origin=-(size // 2))[:n]
    out[:n - lo] = tail[lo:]
    return out


@njit(cache=True)
def _until(left: np.ndarray, right: np.ndarray, lo: int, hi: int, first: int,
           last: int) -> np.ndarray:  # pragma: no cover (compiled)
    """For t in first .. last: max over i in [t+lo, t+hi] (hi < 0: to the end, lo = 0) of
    min(right[i], min left[t .. i-1]); -inf elsewhere (never read)."""
    n = len(left)
    out = np.full(n, -np.inf)
    if hi < 0:
        # Untimed (rtamt gives it no interval, so lo = 0): the backward recursion
        # rho(t) = max(right(t), min(left(t), rho(t+1))), -inf past the end.
        chain = -np.inf
        for t in range(n - 1, first - 1, -1):
            chain = max(right[t], min(left[t], chain))
            out[t] = chain
        return out
    for t in range(first, last + 1):
        best = -np.inf
        held = np.inf  # min of left over [t, i)
        for i in range(t, min(n, t + hi + 1)):
            if i >= t + lo:
                best = max(best, min(right[i], held))
            held = min(held, left[i])
        out[t] = best
    return out


# ---------------------------------------------------------------------------------------------
# Signals of an episode


def signals(episode, task, *, mass: float) -> dict[str, np.ndarray]:
    """The named signals at physics rate, (p + 1,) each, from an Episode's arrays.

    Controls and forces are held over each physics step; the last sample repeats the last
    step's (the state after the final step has no control of its own).
    """
    states = episode.physics_states
    n = len(states)
    p = len(episode.physics_controls)

    def held(values: np.ndarray) -> np.ndarray:
        out = np.zeros((n, values.shape[1]))
        out[:p] = values[:p]
        if p:
            out[p:] = values[p - 1]
        return out

    controls = held(episode.physics_controls)
    per_interval = episode.steps_per_interval
    kicks = episode.weather.kicks[:, 2:] / task.dt
    force = mass * np.repeat(kicks, per_interval, axis=0)[:p]
    if episode.weather.gust is not None:
        force = force + mass * episode.weather.gust[:p]
    force = held(force)
    air = held(episode.weather.air[:p]) if episode.weather.air is not None else np.zeros((n, 2))
    position = states[:, :2]
    return {
        "t": episode.physics_times, "px": states[:, 0], "py": states[:, 1],
        "vx": states[:, 2], "vy": states[:, 3],
        "dist": np.linalg.norm(position - task.x_goal[:2], axis=1),
        "speed": np.hypot(states[:, 2], states[:, 3]),
        "ux": controls[:, 0], "uy": controls[:, 1],
        "unorm": np.hypot(controls[:, 0], controls[:, 1]), "a_max": np.full(n, task.a_max),
        "wind_fx": force[:, 0], "wind_fy": force[:, 1], "air_vx": air[:, 0], "air_vy": air[:, 1],
    }


# ---------------------------------------------------------------------------------------------
# Requirements of a scenario


def shipped(scenario) -> dict[str, str]:
    """The named requirements that ship with the scenarios, for this one's duration.

    bound: the norm bound at every physics step, to the relative 1e-7 the harness allows a
    solver's point on the cone (metrics.BOUND_RTOL: bound_violation_steps counts the same);
    arrives: inside the 0.5 m ball around the goal for the episode's last second; wall: never
    below y = -1 m, a keep-out 1 m below the seed's plan (which never goes below y = 0): a
    controller that holds the plan keeps clear, one that drifts in the wind crosses it.
    """
    duration = scenario.n_intervals * scenario.task.dt
    start = max(0.0, duration - 1.0)
    return {
        # 1 + metrics.BOUND_RTOL, written out (metrics imports this module; a test holds it).
        "bound": "always (unorm <= 1.0000001 * a_max)",
        "arrives": f"always[{_seconds(start)},{_seconds(duration)}] (dist <= 0.5)",
        "wall": "always (py >= -1)",
    }


def _seconds(value: float) -> str:
    """A time as the shortest decimal that is the same float (0.1 * 51 is 5.1, not 5.1000..1)."""
    return format(round(value, 9), "g")


def parse_require(text: str, scenario) -> tuple[str, str]:
    """`--require NAME=FORMULA`, or a shipped NAME alone, as (name, formula).

    Raises:
      RequirementError: no name, or a bare name that is not a shipped one.
    """
    name, sep, formula = text.partition("=")
    name = name.strip()
    if not sep:
        known = shipped(scenario)
        if name not in known:
            raise RequirementError(f"--require {text!r}: give NAME=FORMULA, or one of the shipped "
                                   f"requirements: {', '.join(known)}")
        return name, known[name]
    if not name:
        raise RequirementError(f"--require {text!r}: no name before '='; give NAME=FORMULA")
    return name, formula.strip()


def compile_all(scenario) -> tuple[Compiled, ...]:
    """Every requirement of the scenario, checked for its episode length and timestep."""
    from harness.plants.analytic import steps_per_interval

    n_samples = scenario.n_intervals * steps_per_interval(scenario.task.dt,
                                                         scenario.sim.timestep) + 1
    return tuple(compile_requirement(name, formula, timestep=scenario.sim.timestep,
                                     n_samples=n_samples)
                 for name, formula in scenario.requirements)


def report(run) -> dict:
    """The run JSON's `requirements`: {NAME: {formula, robustness, satisfied}}. A diverged
    episode has no robustness (null) and is not satisfied: its signals end where physics did."""
    compiled = compile_all(run.scenario)
    if not compiled:
        return {}
    episode = run.episode
    if episode.divergence is not None:
        return {c.name: {"formula": c.formula, "robustness": None, "satisfied": False}
                for c in compiled}
    values = signals(episode, run.scenario.task, mass=run.scenario.sim.mass)
    out = {}
    for c in compiled:
        rho = robustness(c, values)
        out[c.name] = {"formula": c.formula, "robustness": rho if math.isfinite(rho) else None,
                       "satisfied": bool(rho >= 0)}
    return out
