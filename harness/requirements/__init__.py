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

Modules:
  formula   the tree, rtamt's parse, the checks (signals, intervals, horizon, units)
  evaluate  robustness traces: sliding min/max, a compiled `until`
  episode   an Episode's signals (the point mass's own; every other robot's from its
            definition: its channels by name, dist, heading_error, fuel, u_max, wind_<channel>),
            the shipped requirements of each, --require specs, the run JSON
"""

from harness.requirements.episode import (
    METRIC,
    column,
    compile_all,
    parse_require,
    report,
    requirement_of,
    robot_signal_units,
    robot_signals,
    run_signals,
    shipped,
    signal_units,
    signals,
    warnings,
)
from harness.requirements.evaluate import evaluate, robustness
from harness.requirements.formula import (
    NAME,
    SIGNALS,
    Arith,
    Compare,
    Compiled,
    Const,
    Logic,
    RequirementError,
    Signal,
    Temporal,
    Until,
    compile_requirement,
    drawable,
)

__all__ = ["METRIC", "NAME", "SIGNALS", "Arith", "Compare", "Compiled", "Const", "Logic",
           "RequirementError", "Signal", "Temporal", "Until", "column", "compile_all",
           "requirement_of",
           "compile_requirement", "drawable", "evaluate", "parse_require", "report",
           "robot_signal_units", "robot_signals", "robustness", "run_signals", "shipped",
           "signal_units", "signals", "warnings"]
