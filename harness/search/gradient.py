"""The margin's gradient in z on the planning model: one model pass (the closed loop on the
ideal ZOH plant, then an adjoint pass back through it) instead of one episode per direction.

The closed loop on the ideal plant, call i of n (hold of r physics steps from step s_i):
    m_i = x_i + n_i                    n_i = std * z_sensor_i (sensor noise)
    u_i = kappa_i(m_i)                 J_i = du/dx, the controller's sensitivity()
    x_{i+1} = Phi x_i + Gamma u_i + sum_j P_{r-1-j} f_{s_i+j} + [i ends interval k] w_k
with (Phi, Gamma, P) the hold's ZOH powers (harness.plants.analytic.ZOHPropagator), f the force
gusts per unit mass and w_k = L z_k the kicks. The margin g(x_n) of the last state; its adjoint
lambda_n = dg/dx_n, then backward
    mu_i = Gamma' lambda_{i+1}    (dg/du_i)
    lambda_i = Phi' lambda_{i+1} + J_i' mu_i
gives dg/dw_k = lambda at the end of interval k, dg/dn_i = J_i' mu_i, dg/df_s = P' lambda, and
through the wind law (w = L z; the gusts' Ornstein-Uhlenbeck filter, whose adjoint is the same
filter run backwards) dg/dz. Piecewise: exact where every call's controller is differentiable
(an MPC whose active set is not degenerate, a TVLQR control off the ball's surface).

A requirement's robustness reads every physics-rate sample, not only x_n: its adjoints
(harness.search.robustness_gradient) enter each hold's interior states through the hold's
powers, its held controls through mu_i, and its wind force signals the kicks and gusts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.disturbance import layout
from harness.errors import ControllerError
from harness.plants import Divergence
from harness.plants.analytic import AnalyticPlant, ZOHPropagator
from harness.wind import covariance_root, weather_from_normals

# The margins a model pass differentiates: the norm of the final error's part (positions, or
# the whole state) about the goal.
METRICS = {"final_position_error": slice(0, 2), "final_state_error": slice(0, 4)}


@dataclass(frozen=True, eq=False)
class ModelGradient:
    """One model pass at a point z.

    Attributes:
      margin: g on the ideal plant (the twin), or None when it diverged.
      gradient: (layout.size,) dg/dz, or None where the closed loop is not differentiable
        there (see reason).
      reason: why there is no gradient ("" when there is one).
      control_adjoint: (n_calls, 2) dg/du_i, what an error in each control costs (None
        without a gradient).
    """

    margin: float | None
    gradient: np.ndarray | None
    reason: str = ""
    control_adjoint: np.ndarray | None = None


def unsupported(scenario, failure, controller) -> str | None:
    """Why a model pass cannot give this search's gradient (one phrase), or None."""
    if scenario.robot != "point-mass":
        return robot_unsupported(scenario.robot)
    if failure.metric not in METRICS and failure.requirement is None:
        return (f"the margin of {failure.metric} is not differentiated (model gradients: "
                f"{', '.join(METRICS)} or requirement:NAME)")
    if failure.requirement is not None and _has_until(scenario, failure.requirement):
        return f"requirement:{failure.requirement} has an `until`, which is not differentiated"
    if not callable(getattr(controller, "sensitivity", None)):
        return f"the controller {scenario.controller} has no sensitivity() (du/dx)"
    if getattr(getattr(controller, "config", None), "offset_free", False):
        return "the offset-free MPC's control depends on its estimator's state, not x alone"
    if scenario.timing.delay_steps or scenario.timing.latency != "none":
        return "timing delays the controls: the model pass holds each control at once"
    if scenario.wind.gusts == "air":
        return "wind.gusts=air blows through MuJoCo's fluid model, which the ideal plant lacks"
    return None


def robot_unsupported(robot: str) -> str:
    """Why no model pass differentiates a search on `robot` (not the point mass)."""
    return (f"the model pass differentiates the point mass's ideal ZOH plant and its "
            f"controllers' sensitivities, and robot {robot} has neither")


def _has_until(scenario, name: str) -> bool:
    from harness.requirements import compile_all
    from harness.requirements.formula import Until

    def walk(node) -> bool:
        if isinstance(node, Until):
            return True
        children = [getattr(node, key, None) for key in ("arg", "left", "right")]
        children += list(getattr(node, "args", ()) or ())
        return any(walk(child) for child in children if child is not None
                   and not isinstance(child, (str, int, float)))

    return any(walk(c.root) for c in compile_all(scenario) if c.name == name)


def model_gradient(scenario, failure, controller, z: np.ndarray) -> ModelGradient:
    """The closed loop of `controller` on the ideal plant at z (layout(scenario).size,) and
    the gradient of failure's margin there (unsupported() must be None)."""
    shape = layout(scenario)
    normals = shape.unflatten(z)
    task = scenario.task
    weather = weather_from_normals(scenario.wind, task.wind_covariance, normals,
                                   timestep=scenario.sim.timestep)
    plant = AnalyticPlant(dt=task.dt, timestep=scenario.sim.timestep)
    loop = _closed_loop(scenario, controller, plant, weather, normals)
    if loop is None:
        return ModelGradient(margin=None, gradient=None, reason="the ideal model diverged")
    states, controls, gains, refused = loop
    if failure.requirement is None:
        margin, adjoints = _metric_adjoint(failure, task, states[-1])
    else:
        margin, adjoints = _requirement_adjoint(scenario, failure, weather, states, controls,
                                                plant.steps_per_interval)
    if refused is not None or isinstance(adjoints, str):
        return ModelGradient(margin, None, refused or adjoints)
    kicks, gusts, noise, dcontrols = _backward(scenario, plant, adjoints, gains)
    return ModelGradient(margin, _in_normals(scenario, shape, kicks, gusts, noise), "",
                         dcontrols)


def _metric_adjoint(failure, task, final: np.ndarray):
    """(g, its adjoints) of a final-error metric: only the last state's, (4,)."""
    part = METRICS[failure.metric]
    error = final[part] - task.x_goal[part]
    value = float(np.linalg.norm(error))
    margin = failure.margin(value)
    if value == 0.0:
        return margin, f"{failure.metric} is 0, where its norm has no gradient"
    adjoint = np.zeros(4)
    adjoint[part] = error / value
    if failure.op in (">", ">="):  # g = threshold - value
        adjoint = -adjoint
    return margin, _Adjoints(final=adjoint)


def _requirement_adjoint(scenario, failure, weather, states, controls, per_interval):
    """(g = the robustness, its adjoints in the physics-rate states, controls, kicks and
    gusts), or (g, why not) where the formula is not differentiated."""
    from types import SimpleNamespace

    from harness.requirements import compile_all
    from harness.requirements.episode import signals
    from harness.requirements.evaluate import robustness
    from harness.search.robustness_gradient import (
        NotDifferentiated,
        loop_adjoints,
        signal_adjoints,
    )

    (compiled,) = [c for c in compile_all(scenario) if c.name == failure.requirement]
    p = len(states) - 1
    held = np.repeat(controls, p // len(controls), axis=0)
    episode = SimpleNamespace(physics_states=states, physics_controls=held,
                              physics_times=np.arange(p + 1) * scenario.sim.timestep,
                              steps_per_interval=per_interval, weather=weather)
    values = signals(episode, scenario.task, mass=scenario.sim.mass)
    rho = robustness(compiled, values)
    if not np.isfinite(rho):
        return None, f"the robustness of {failure.requirement} is {rho}"
    margin = failure.margin(rho)
    try:
        state, control, kicks, force = loop_adjoints(
            signal_adjoints(compiled.root, values), values, scenario.task,
            mass=scenario.sim.mass, per_interval=per_interval)
    except NotDifferentiated as error:
        return margin, f"requirement:{failure.requirement}: {error}"
    return margin, _Adjoints(final=state[-1], states=state[:-1], held=control, kicks=kicks,
                             force=force)


@dataclass(frozen=True, eq=False)
class _Adjoints:
    """dg/d of what the margin reads: the last state (4,); for a requirement also every
    physics-rate state before it (p, 4; [0] the fixed start), the held controls (p, 2), and the
    kicks (n_intervals, 4) and force gusts (p, 2) as the signals read them."""

    final: np.ndarray
    states: np.ndarray | None = None
    held: np.ndarray | None = None
    kicks: np.ndarray | None = None
    force: np.ndarray | None = None


def _closed_loop(scenario, controller, plant, weather, normals):
    """Run the loop as harness.runner does (no delay): (physics-rate states (p + 1, 4), each
    call's control (n, 2), J (n, 2, 4), refusal or None), or None when the ideal model
    diverged."""
    task = scenario.task
    per_interval = plant.steps_per_interval
    replan_every = scenario.replan_every or per_interval
    holds = per_interval // replan_every
    n_calls = len(weather.kicks) * holds
    noise = None
    if scenario.sensor.noisy:
        noise = normals.sensor * np.asarray(scenario.sensor.noise_std)
    controller.reset(task)
    plant.reset(task.x_start)
    x = plant.state()
    gains = np.zeros((n_calls, 2, 4))
    states, controls = [x[None]], np.zeros((n_calls, 2))
    refused = None
    for i in range(n_calls):
        step = i * replan_every
        measured = x + 0.0 if noise is None else x + noise[i]
        u = np.asarray(controller.act(step * plant.timestep, measured.copy()), dtype=float)
        if refused is None:
            J = _sensitivity(controller, step * plant.timestep)
            if J is None:
                refused = (f"the controller gives no du/dx at call {i} (t = "
                           f"{step * plant.timestep:.3f} s: a degenerate active set)")
            else:
                gains[i] = J
        gust = None if weather.gust is None else weather.gust[step:step + replan_every]
        try:
            states.append(plant.advance(u, weather.kicks[i // holds], replan_every, gust=gust))
        except Divergence:
            return None
        controls[i] = u
        x = plant.state()
    return np.concatenate(states), controls, gains, refused


def _sensitivity(controller, t: float) -> np.ndarray | None:
    """controller.sensitivity() checked: (2, 4) finite, or None; anything else (a user's
    controller may return or raise anything) a ControllerError naming it."""
    try:
        J = controller.sensitivity()
    except Exception as error:  # a user's controller: report, don't crash
        raise ControllerError(f"{type(controller).__name__}.sensitivity() raised "
                              f"{type(error).__name__} at t={t:.3f} s: {error}") from error
    if J is None:
        return None
    J = np.asarray(J, dtype=float) if isinstance(J, (np.ndarray, list, tuple)) else None
    if J is None or J.shape != (2, 4) or not np.all(np.isfinite(J)):
        raise ControllerError(f"{type(controller).__name__}.sensitivity() at t={t:.3f} s must "
                              f"return du/dx as 2 x 4 finite numbers or None")
    return J


def _backward(scenario, plant, adjoints: _Adjoints, gains):
    """The adjoint pass: dg/d(kicks (n_intervals, 4), force gusts (n_physics, 2) or None,
    sensor noise (n_calls, 4) or None, controls (n_calls, 2)). A requirement's adjoints of the
    states inside a hold enter through the hold's powers (x(s_i + j) = phi_j x_i + gamma_j u_i
    + sum_{l<j} P_{j-1-l} f_{s_i+l}); of the state ending it, as the next call's."""
    per_interval = plant.steps_per_interval
    replan_every = scenario.replan_every or per_interval
    holds = per_interval // replan_every
    n_calls = len(gains)
    phi, gamma, impulse = ZOHPropagator(scenario.sim.timestep, scenario.task.dt).powers(
        replan_every)
    Phi, Gamma = phi[-1], gamma[-1]
    pushes = impulse[::-1]  # pushes[j]: the hold's end state per unit force over its step j
    kicks = np.zeros((n_calls // holds, 4)) if adjoints.kicks is None else adjoints.kicks.copy()
    gusts = None if scenario.wind.gusts == "none" else np.zeros((n_calls * replan_every, 2))
    if gusts is not None and adjoints.force is not None:
        gusts += adjoints.force
    noise = np.zeros((n_calls, 4)) if scenario.sensor.noisy else None
    controls = np.zeros((n_calls, 2))
    lam = adjoints.final
    for i in range(n_calls - 1, -1, -1):  # lam is dg/dx_{i+1} on entry
        begin, end = i * replan_every, (i + 1) * replan_every
        direct = np.zeros(4)  # dg/dx_i through the hold's own interior states
        mu = np.zeros(2)
        if adjoints.states is not None:
            if end < len(adjoints.states):
                lam = lam + adjoints.states[end]  # x_{i+1} is also a sample of the signals
            mu += adjoints.held[begin:end].sum(axis=0)
            direct, inner = _interior(adjoints.states[begin + 1:end], phi, gamma, impulse)
            mu += inner[0]
            if gusts is not None:
                gusts[begin:end - 1] += inner[1]
        if i % holds == holds - 1:
            kicks[i // holds] += lam
        if gusts is not None:
            gusts[begin:end] += np.einsum("jrc,r->jc", pushes, lam)
        mu += Gamma.T @ lam
        controls[i] = mu
        feedback = gains[i].T @ mu
        if noise is not None:
            noise[i] = feedback
        lam = Phi.T @ lam + feedback + direct
    return kicks, gusts, noise, controls


def _interior(adjoint: np.ndarray, phi, gamma, impulse):
    """The hold's interior states' adjoints a_j (r - 1, 4), j = 1 .. r - 1, as (dg/dx_i (4,),
    (dg/du_i (2,), dg/df_{s_i + l} (r - 1, 2)))."""
    direct, control = np.zeros(4), np.zeros(2)
    force = np.zeros((len(adjoint), 2))
    for index in np.flatnonzero(np.any(adjoint != 0, axis=1)):
        j, a = index + 1, adjoint[index]
        direct += phi[j - 1].T @ a
        control += gamma[j - 1].T @ a
        force[:j] += np.einsum("lrc,r->lc", impulse[:j][::-1], a)
    return direct, (control, force)


def _in_normals(scenario, shape, kicks, gusts, noise) -> np.ndarray:
    """dg/dz (shape.size,) from dg/d(kicks, force gusts, sensor noise), through the wind law."""
    parts = {"kicks": kicks @ covariance_root(scenario.task.wind_covariance)}  # w = L z
    if gusts is not None:
        parts["gusts"] = _ou_adjoint(gusts, scenario.wind, scenario.sim.timestep)
    if noise is not None:
        parts["sensor"] = noise * np.asarray(scenario.sensor.noise_std)
    return np.concatenate([parts[name].ravel() for name, _, _ in shape.blocks()])


def _ou_adjoint(gradient: np.ndarray, wind, timestep: float) -> np.ndarray:
    """dg/dxi (n, 2) of the gust normals from dg/dgust (n, 2): harness.wind.ou_from_normals is
    gust = mean + std * filter(c * xi) (c = 1 for the first row, sqrt(1 - phi^2) after it),
    filter_t = sum_{s<=t} phi^(t-s) (.)_s; its transpose sums forward in time, the filter run
    on the reversed series."""
    from scipy.signal import lfilter

    phi = np.exp(-timestep / wind.tau)
    backward = lfilter([1.0], [1.0, -phi], gradient[::-1] * np.asarray(wind.std), axis=0)[::-1]
    backward = np.array(backward)
    backward[1:] *= np.sqrt(-np.expm1(-2 * timestep / wind.tau))
    return backward
