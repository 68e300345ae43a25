"""Every physics key refuses what it cannot mean, in one message naming the key, and the
analytic plant refuses every plant physics it lacks by name (scenarios.Scenario.check)."""

import pytest

from harness import scenarios


@pytest.mark.parametrize("assignment, message", [
    ("wind.gusts=storm", "wind.gusts must be one of none, force, air"),
    ("wind.tau=0", "wind.tau must be a finite number > 0"),
    ("wind.std=-0.5", "wind.std must be >= 0"),
    ("wind.std=[0.5, -0.1]", "wind.std must be >= 0"),
    ("wind.density=-1", "wind.density must be a finite number >= 0"),
    ("timing.delay_steps=-1", "timing.delay_steps must be an integer >= 0"),
    ("timing.cpu_factor=0", "timing.cpu_factor must be a finite number > 0"),
    ("sensor.noise_std=-0.01", "sensor.noise_std must be a number or 4 numbers >= 0"),
    ("sensor.noise_std=[0.1, 0.1, 0.1]", "sensor.noise_std must be a number or 4 numbers"),
    ("sensor.noise_std=[0.1, 0.1, 0.1, -0.1]", "sensor.noise_std must be a number or 4"),
])
def test_a_meaningless_physics_value_is_refused_naming_its_key(assignment, message):
    with pytest.raises(ValueError, match="^" + message.replace("[", r"\[")):
        scenarios.with_overrides(scenarios.get("mpc-wind"), [assignment])


def test_a_boolean_is_not_a_delay():
    """JSON true is an int subclass in Python: as a delay it would be 1 step by accident."""
    with pytest.raises(ValueError, match="timing.delay_steps must be an integer >= 0"):
        scenarios.TimingConfig(delay_steps=True)


@pytest.mark.parametrize("assignment", ["sim.mass_scale=1.3", "sim.thrust_scale=0.8",
                                        "sim.actuator_tau=0.05"])
def test_the_analytic_plant_refuses_each_plant_physics_by_name(assignment):
    with pytest.raises(ValueError, match=f"cannot do {assignment}; use sim.plant=mujoco"):
        scenarios.with_overrides(scenarios.get("mpc-wind"), [assignment, "sim.plant=analytic"])


@pytest.mark.parametrize("overrides, words", [
    (["controller=open-loop", "mpc.offset_free=true"], "no effect with controller=open-loop"),
    (["controller=mpc", "mpc.disturbance_std=0.5"], "without the offset-free estimator"),
    (["controller=tvlqr", "mpc.measurement_std=0.1"], "without the offset-free estimator"),
])
def test_the_estimators_keys_are_refused_where_they_would_do_nothing(overrides, words):
    with pytest.raises(ValueError, match=words):
        scenarios.with_overrides(scenarios.get("mpc-wind"), overrides)
    # ... and taken where they act, whichever order the controller comes in.
    scenarios.with_overrides(scenarios.get("mpc-wind"),
                             ["mpc.disturbance_std=0.5", "controller=mpc-offset-free"])
