"""How often `estimate`'s 95 % interval covers the truth, per method, budget and radius.

    .venv/bin/python benchmarks/estimate_coverage.py [--repeats 100] [--methods ce,ce-model,subset]
        [--budgets 1500,3000,10000] [--radii 20,25,30]

The exact case: the open-loop plan in the seed's wind on the ideal model, whose final position
is a linear map of the 102 kick normals, p = sum_m (N - m) dt sqrt(0.1) z_m per axis, so that
||p|| is Rayleigh with sigma^2 = 0.1 dt^2 sum_{m<=50} m^2 (sigma = 6.5517 m) and P(||p|| > R)
= exp(-R^2 / (2 sigma^2)): 9.47e-3, 6.89e-4 and 2.80e-5 at R = 20, 25 and 30 m. The map is
evaluated here, without the harness's episodes (an episode of the ideal plant computes the
same p: tests/test_search.py holds the two to each other), so that hundreds of repetitions
take minutes. Each repetition is `estimate` on its own seed; a run that does not reach the
failure domain states a bound (P <= its figure), counted apart: its claim holds when the bound
is above the truth.

`ce-model` is cross entropy with its subspace from model gradients (estimate --gradient
model): here the map's exact gradient, as a model pass of the ideal plant gives it (no episode).

Prints one line per cell: the repetitions whose interval covered, the ones reached, the bounds
that held, and the median relative error. With 100 repetitions an interval that covers 95 % of
the time is seen covering 90 or fewer with probability 2 %.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

DT, N = 0.1, 50
LEVERS = DT * np.arange(N, -1, -1) * math.sqrt(0.1)  # interval m's kick moves p by (N - m) dt
SIGMA = math.sqrt(float(LEVERS @ LEVERS))


class RingMap:
    """An evaluator (harness.search.points.Evaluator's interface) of the exact map: margins
    of `final_position_error > R` at standard-normal points, counted against a budget."""

    def __init__(self, radius: float, budget: int):
        from harness.scenarios import configurations
        from harness.search.failure import parse_fails
        from harness.search.points import space

        self.failure = parse_fails(f"final_position_error > {radius}")
        self.budget, self.episodes = budget, 0
        (config,) = configurations(["lqr-wind"], sim="analytic")
        self.space = space(config.scenario)  # 102 active normals: each interval's (vx, vy)

    @property
    def left(self) -> int:
        return self.budget - self.episodes

    def gradients(self, Y):
        """The margin's exact gradients at the rows of Y (what a model pass gives: no
        episode): g = R - ||p||, so dg/dy = -(p / ||p||) . dp/dy, dp/dy the kicks' levers."""
        from harness.search.gradient import ModelGradient

        out = []
        for y in np.atleast_2d(Y):
            p = np.array([y[0::2] @ LEVERS, y[1::2] @ LEVERS])
            gradient = np.empty(len(y))
            gradient[0::2], gradient[1::2] = -p[0] / np.hypot(*p) * LEVERS, \
                -p[1] / np.hypot(*p) * LEVERS
            out.append(ModelGradient(float(self.failure.margin(float(np.hypot(*p)))), gradient,
                                     ""))
        return out

    def margins(self, Y):
        from harness.search.points import BudgetExhausted

        Y = np.atleast_2d(Y)
        if self.episodes + len(Y) > self.budget:
            raise BudgetExhausted
        self.episodes += len(Y)
        error = np.hypot(Y[:, 0::2] @ LEVERS, Y[:, 1::2] @ LEVERS)
        return np.array([self.failure.margin(float(e)) for e in error])


def cell(method: str, budget: int, radius: float, repeats: int) -> str:
    from harness.errors import EstimateError
    from harness.search.estimate import estimate

    truth = math.exp(-radius**2 / (2 * SIGMA**2))
    covered = reached = held = refused = failed = 0
    errors = []
    started = time.perf_counter()
    for seed in range(repeats):
        try:
            found = estimate(RingMap(radius, budget), seed=seed, method=method.split("-")[0],
                             gradient="model" if method.endswith("-model") else "fd")
        except ValueError:  # a budget the method refuses
            refused += 1
            continue
        except EstimateError:  # OpenTURNS gave up on a level (said, exit 1, by the command)
            failed += 1
            continue
        if found.reached:
            reached += 1
            covered += found.ci[0] <= truth <= found.ci[1]
            errors.append(found.probability / truth - 1)
        else:
            held += found.probability >= truth
    median = f"{np.median(errors):+.2f}" if errors else "-"
    return (f"{method:6s} budget {budget:6d}  R {radius:4.1f} m  P {truth:.3g}: covered "
            f"{covered}/{reached} reached ({covered / reached:.0%})" if reached else
            f"{method:6s} budget {budget:6d}  R {radius:4.1f} m  P {truth:.3g}: none reached") + (
            f", bounds held {held}/{repeats - reached - refused - failed}, refused {refused}, "
            f"failed {failed}, median "
            f"relative error {median}, {time.perf_counter() - started:.0f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=100)
    parser.add_argument("--methods", default="ce,ce-model,subset")
    parser.add_argument("--budgets", default="1500,3000,10000")
    parser.add_argument("--radii", default="20,25,30")
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # OpenTURNS' chatter on a level's degenerate statistics
    print(f"exact ring: sigma {SIGMA:.5g} m, {args.repeats} repetitions a cell", flush=True)
    for method in args.methods.split(","):
        for budget in (int(b) for b in args.budgets.split(",")):
            for radius in (float(r) for r in args.radii.split(",")):
                print(cell(method, budget, radius, args.repeats), flush=True)


if __name__ == "__main__":
    main()
