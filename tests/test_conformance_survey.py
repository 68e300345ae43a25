"""check-model's operating points and its survey: each feature of an MJCF that makes the plant
depart from a double integrator is named, one edit of the point mass at a time, and what does
not depart (contacts switched off) is not. The oracle is the edit itself: the test writes the
feature into the file and expects its name and value back."""

import numpy as np
import pytest

from harness.conformance import check_model, default_points, survey
from harness.plants.mujoco import MujocoPlant
from harness.scenarios import MODELS_DIR

POINT_MASS = (MODELS_DIR / "point_mass.xml").read_text()


def plant_of(tmp_path, text, **options):
    path = tmp_path / "edited.xml"
    path.write_text(text)
    return MujocoPlant(path, dt=0.1, timestep=0.001, **options)


def edited(old, new):
    assert POINT_MASS.count(old) >= 1, old
    return POINT_MASS.replace(old, new, 1)


def test_default_points_are_at_rest_and_moving_coasting_and_at_full_thrust(task):
    """Every thrusting point is on the bound ||u|| = a_max (where a saturating actuator would
    first show), along an axis and along a diagonal, both at the start and moving."""
    points = default_points(task)
    thrusts = [np.asarray(u) for _, u in points if np.any(u)]
    assert len(thrusts) >= 3 and any(not np.any(u) for _, u in points)
    for u in thrusts:
        assert np.hypot(*u) == pytest.approx(task.a_max, rel=1e-12), u
    assert any(np.count_nonzero(u) == 1 for u in thrusts)
    assert any(np.count_nonzero(u) == 2 for u in thrusts)
    moving = [np.asarray(x) for x, _ in points if np.any(np.asarray(x)[2:])]
    assert moving and any(np.any(u) for x, u in points if np.any(np.asarray(x)[2:]))


@pytest.mark.parametrize("prop, value", [("damping", "0.5"), ("armature", "0.25"),
                                         ("frictionloss", "0.125"), ("stiffness", "3")])
def test_each_joint_property_that_departs_is_named_with_its_value(tmp_path, prop, value):
    """On joint 'y', after a free body whose 6 dofs put 'y' at joint 2 but dof 7, so a
    per-joint property (stiffness) and a per-dof one (the rest) are each read at their own
    index. The extra dofs are named too."""
    text = edited('<body name="robot"', '<body name="loose" pos="3 3 1"><freejoint/>'
                  '<geom size="0.1" mass="1" contype="0" conaffinity="0"/></body>'
                  '<body name="robot"')
    marker = 'axis="0 1 0" limited="false"'
    head, tail = text.split(marker)
    tail = tail.replace(f'{prop}="0"', f'{prop}="{value}"', 1)
    findings = survey(plant_of(tmp_path, head + marker + tail))
    assert f"joint 'y' has {prop}={float(value):g}" in findings
    assert not any(f.startswith("joint 'x' has") for f in findings)
    assert "the model has 8 degrees of freedom, the planner 2" in findings


def test_a_joint_axis_in_the_plane_but_not_x_is_named(tmp_path):
    findings = survey(plant_of(tmp_path, edited('axis="1 0 0"', 'axis="0.8 0.6 0"')))
    assert "joint 'x' slides along [0.8, 0.6, 0.0] in the world, not [1.0, 0.0, 0.0]" in findings


@pytest.mark.parametrize("motor, finding", [
    ('<general name="ax" joint="x" gainprm="2"', "actuator 'ax' delivers 2 N per unit of ctrl"),
    ('<general name="ax" joint="x" biastype="affine" biasprm="0 0 -1"',
     "actuator 'ax' delivers 1 N per unit of ctrl"),
])
def test_an_actuator_gain_or_bias_is_named(tmp_path, motor, finding):
    """gear x gainprm is the thrust per ctrl (a general actuator's gain, not only its gear),
    and a bias term (here a velocity feedback) is a departure at gain 1 too."""
    findings = survey(plant_of(tmp_path, edited('<motor name="ax" joint="x"', motor)))
    assert any(f.startswith(finding) for f in findings), findings


def test_the_mass_is_the_robots_subtree(tmp_path):
    """A 0.25 kg payload on a child body (no joint) rides along: the robot weighs 1.25 kg."""
    text = edited('rgba="0.2 0.5 0.9 1"/>\n    </body>',
                  'rgba="0.2 0.5 0.9 1"/>\n      <body name="payload"><geom size="0.05" '
                  'mass="0.25" contype="0" conaffinity="0"/></body>\n    </body>')
    findings = survey(plant_of(tmp_path, text))
    assert "the robot's mass is 1.25 kg, the planner's sim.mass 1 kg" in findings


def test_a_heavier_robot_planned_with_its_own_mass_conforms(task, tmp_path):
    """A 2 kg point mass with sim.mass = 2: ctrl = 2 u, so it is the planning model (the
    affine part, A and B all within the tolerance) and nothing is named."""
    result = check_model(plant_of(tmp_path, POINT_MASS.replace('mass="1"', 'mass="2"'),
                                  mass=2.0), task)
    assert result.passed, (result.error, result.findings)


def test_viscosity_alone_is_a_fluid_force(tmp_path):
    findings = survey(plant_of(tmp_path, POINT_MASS, density=0.0, viscosity=1.81e-5))
    assert any(f.startswith("fluid forces: opt.density=0, opt.viscosity=1.81e-05")
               for f in findings), findings


COLLIDING = POINT_MASS.replace('contype="0"\n          conaffinity="0"', 'contype="1"\n'
                               '          conaffinity="1"').replace(
    'size="0.1" mass="1" contype="0" conaffinity="0"', 'size="0.1" mass="1" contype="1" '
    'conaffinity="1"')


def test_two_geoms_that_can_collide_are_named_only_when_contacts_are_on(tmp_path):
    """The floor and the robot both collide: named when contacts are on, and not when the
    file disables them (as the point mass does), since then nothing touches."""
    assert COLLIDING != POINT_MASS
    on = survey(plant_of(tmp_path, COLLIDING.replace('<flag contact="disable"/>', '')))
    assert "contacts are on and geoms floor, robot can collide" in on
    off = survey(plant_of(tmp_path, COLLIDING))
    assert not any("contacts" in f for f in off)
