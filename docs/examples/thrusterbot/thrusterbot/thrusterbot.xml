<!-- thrusterbot: a 2 kg puck on an air table, two slide joints, four one-way thrusters
     (+x, -x, +y, -y), each 0 to 1 N (ctrlrange: MuJoCo clamps, as a valve saturates). Nothing
     else acts on it: no gravity, contact, damping or joint limits, so the planning model of
     thrusterbot/__init__.py is its physics. -->
<mujoco model="thrusterbot">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="puck" pos="0 0 0.05">
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <geom type="cylinder" size="0.1 0.02" mass="2" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="east" joint="x" gear="1" ctrllimited="true" ctrlrange="0 1"/>
    <motor name="west" joint="x" gear="-1" ctrllimited="true" ctrlrange="0 1"/>
    <motor name="north" joint="y" gear="1" ctrllimited="true" ctrlrange="0 1"/>
    <motor name="south" joint="y" gear="-1" ctrllimited="true" ctrlrange="0 1"/>
  </actuator>
</mujoco>
