<!-- The free-flyer in air: point_mass.xml with a body big enough for the wind to matter.
     MuJoCo's default fluid model (inertia box) replaces each body by the uniform box with its
     mass and inertia and pushes it with the quadratic drag 1/2 rho s_j s_k |v_i| v_i along
     each axis i (s the box's sides, v the body's velocity relative to the air) plus the
     viscous 3 pi mu d v (d the mean side). A 0.6 m cube of 1 kg (a light shell, like an
     indoor blimp or a fan-driven testbed robot) has s = 0.6 m: in air (1.204 kg/m^3) that is
     0.217 N per (m/s)^2, so a 2.5 m/s breeze pushes with 1.35 N and each m/s of gust adds
     ~1.1 N: of the order of the seed's kicks (3.2 N rms over an interval) yet below a_max
     (2 N), so the robot can hold its ground in the steady part.
     The harness sets opt.density, opt.viscosity and opt.wind from the config (wind.*); the
     file's own zeros keep it still air when the config says nothing. -->
<mujoco model="point_mass_air">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 0" density="0" viscosity="0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1"/>
    <body name="robot" pos="0 0 0.3">
      <joint name="x" type="slide" axis="1 0 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <joint name="y" type="slide" axis="0 1 0" limited="false" damping="0" stiffness="0"
             armature="0" frictionloss="0"/>
      <!-- Uniform box of side 0.6 m and 1 kg: inertia m s^2 / 6 = 0.06 kg m^2 per axis,
           so the fluid model's equivalent box is this box. -->
      <geom name="robot" type="box" size="0.3 0.3 0.3" mass="1" contype="0" conaffinity="0"
            rgba="0.2 0.5 0.9 1"/>
    </body>
  </worldbody>
  <actuator>
    <motor name="ax" joint="x" gear="1" ctrllimited="false" forcelimited="false"/>
    <motor name="ay" joint="y" gear="1" ctrllimited="false" forcelimited="false"/>
  </actuator>
</mujoco>
