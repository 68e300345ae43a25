"""Robustness of a formula on an episode's signals: vectorised, rtamt's discrete-time
semantics (see the package's docstring)."""

from __future__ import annotations

import functools

import numpy as np

from harness.requirements.formula import (
    Arith,
    Compare,
    Compiled,
    Const,
    Logic,
    Signal,
    Temporal,
)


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
        # Here: only a bounded window filters, and a campaign without requirements (its
        # parent and fork server) need not load scipy.ndimage.
        from scipy.ndimage import maximum_filter1d, minimum_filter1d

        size = hi - lo + 1
        # The filter's window is centred: pad the end with the empty value and shift it by
        # origin -(size // 2), so that out[i] covers x[i .. i + size - 1] (odd and even sizes).
        padded = np.concatenate([x, np.full(size, empty)])
        extreme = minimum_filter1d if minimum else maximum_filter1d
        tail = extreme(padded, size, mode="nearest", origin=-(size // 2))[:n]
    out[:n - lo] = tail[lo:]
    return out


def _until(left: np.ndarray, right: np.ndarray, lo: int, hi: int, first: int,
           last: int) -> np.ndarray:
    """_until_loop, compiled on first use."""
    return _compiled_until()(left, right, lo, hi, first, last)


@functools.cache
def _compiled_until():
    # Here, not at the top: numba takes ~0.5 s to import, and only `until` needs it. Every
    # command imports this module with harness.requirements (a campaign's process to print the
    # requirements' warnings and to summarise), most without a single `until`.
    from numba import njit

    return njit(cache=True)(_until_loop)


def _until_loop(left: np.ndarray, right: np.ndarray, lo: int, hi: int, first: int,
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
