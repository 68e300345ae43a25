<!-- The free-flyer as physics: a 1 kg body on two slide joints in the plane, pushed by two
     motors (ctrl = force in N = mass x commanded acceleration) and by the wind (xfrc_applied).
     Everything that would keep it from being a pure double integrator is set explicitly,
     never inherited from <default>: damping, stiffness, armature, friction loss, joint limits,
     actuator limits, gravity and contacts. check-model holds it to the planning model. -->
<mujoco model="point_mass">
  <compiler angle="radian" autolimits="false"/>
  <!-- RK4 reproduces the ZOH model exactly for a held control (its error is zero for a
       polynomial trajectory of degree <= 4); 1 ms is the harness's physics rate. -->
  <option timestep="0.001" integrator="RK4" gravity="0 0 0" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="8 8 0.1" rgba="0.9 0.9 0.9 1" contype="0"
          conaffinity="0"/>
    <body name="robot" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <geom name="robot" type="sphere" size="0.1" mass="1" contype="0" conaffinity="0"
            rgba="0.2 0.5 0.9 1"/>
    </body>
  </worldbody>
  <actuator>
    <!-- The norm bound ||u|| <= a_max is the controller's job: a ctrlrange is a box and
         cannot express it, so the actuators are unlimited and the harness checks the norm. -->
    <motor name="ax" joint="x" gear="1" ctrllimited="false" forcelimited="false"/>
    <motor name="ay" joint="y" gear="1" ctrllimited="false" forcelimited="false"/>
  </actuator>
</mujoco>
