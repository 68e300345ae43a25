<!-- A variant that is NOT the planning model: point_mass.xml with viscous joint damping of
     0.5 N s/m, a drag the planner ignores. check-model must fail on it, and the tests use it as
     the counter-example. -->
<mujoco model="point_mass_damped">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0.5" stiffness="0"
             armature="0" frictionloss="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0.5" stiffness="0"
             armature="0" frictionloss="0"/>
      <geom name="robot" type="sphere" size="0.1" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="ax" joint="x" gear="1" ctrllimited="false" forcelimited="false"/>
    <motor name="ay" joint="y" gear="1" ctrllimited="false" forcelimited="false"/>
  </actuator>
</mujoco>
