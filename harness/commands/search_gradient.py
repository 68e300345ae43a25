"""--gradient as a search runs it: falsify's (model passes where they give this search's
gradient, else finite differences) and estimate's (how cross entropy finds its subspace)."""

from __future__ import annotations


def gradient_mode(requested: str | None, setup, failure) -> str:
    """--gradient as the search runs it: model where a model pass gives this search's
    gradient (the ideal plant, a controller with sensitivity(), a differentiated metric), fd
    otherwise (and on MuJoCo, where the twin's gradient guides only when asked for; and on
    every robot but the point mass, whose ideal twin the model pass is); `--gradient model`
    where no model pass applies is refused, saying why and what is accepted."""
    from harness.search.gradient import METRICS, unsupported

    if requested not in (None, "model", "fd"):
        raise ValueError(f"--gradient must be model or fd, got {requested!r}")
    scenario = setup.scenario
    if scenario.robot != "point-mass":  # finite differences of its own episodes, always
        refuse_model(requested, scenario)
        return "fd"
    reason = unsupported(scenario, failure, setup.controller)
    if requested == "model" and reason is not None:
        raise ValueError(f"--gradient model: {reason}; it needs a controller with "
                         f"sensitivity() (open-loop, tvlqr, mpc), no timing delay and --fails "
                         f"on {', '.join(METRICS)} or a requirement without `until`: use "
                         f"--gradient fd")
    if requested is not None:
        return requested
    return "model" if reason is None and scenario.sim.plant == "analytic" else "fd"


def subspace_mode(requested: str | None, setup, failure, method: str) -> str:
    """estimate's --gradient: how cross entropy finds its subspace. Model passes wherever they
    apply, on MuJoCo too (the twin's gradients: a subspace a little off costs variance, never
    bias, since the importance weights are exact), else finite differences; `--gradient model`
    where none applies is refused as falsify refuses it, and either with another --method."""
    if requested is not None and method != "ce":
        raise ValueError(f"--gradient is how --method ce finds its subspace; --method {method} "
                         f"takes no gradient")
    if requested is not None:
        return gradient_mode(requested, setup, failure)
    if method != "ce" or setup.scenario.robot != "point-mass":
        return "fd"
    from harness.search.gradient import unsupported

    return "model" if unsupported(setup.scenario, failure, setup.controller) is None else "fd"


def refuse_model(requested: str | None, scenario) -> None:
    """`--gradient model` on a robot other than the point mass, refused before anything is
    built: the model pass is the point mass's."""
    from harness.search.gradient import robot_unsupported

    if requested == "model" and scenario.robot != "point-mass":
        raise ValueError(f"--gradient model: {robot_unsupported(scenario.robot)}; use "
                         f"--gradient fd (the default for {scenario.name})")
