<!--
  A pneumatic muscle (PM) lifting a 0.829 kg mass on a vertical slider (seed paper, Fig. 1b).

  Units: SI (m, kg, s, N, Pa). The slide joint's position is the muscle contraction x [m],
  positive up, 0 = fully deflated. The actuator's control is the gauge pressure P [Pa] and its
  force is the seed's eq. 1-5 with Table 1 set C:
      f = F(P) - K(P) x - B(P) xd = P (F1 - K1 x - B1 xd) + (F0 - K0 x - B0 xd)
      gainprm = "F1 -K1 -B1",  biasprm = "F0 -K0 -B0"
  The pressure is clamped to the supply limits 0..600 kPa by ctrlrange.
  Friction (the seed's disturbance, values not given there; our defaults): Coulomb 2 N
  (frictionloss), viscous 5 N*s/m (damping). MuJoCo's default soft friction acts like a
  viscous damper at low speed (1.0 N instead of 2 N at 20 mm/s on MuJoCo 4.1) and lets a stuck mass creep:
  solreffriction timeconst 0.002 s (2 x timestep) makes sliding friction saturate at the
  Coulomb level, solimpfriction d0 = 0.9999 and noslip_iterations = 3 make a stuck mass stay put.
  End stops at -10 mm (muscle stretched past its deflated length) and +50 mm (maximum
  contraction, ~25 % of a 200 mm muscle).
  These numbers are pinned to pm_mujoco/params.py by tests/test_model.py; pm_mujoco rewrites
  them from its parameter objects when it loads this file, so this file is the default plant
  and loads on its own in MuJoCo's viewer:  python -m mujoco.viewer --mjcf=models/pneumatic_muscle.xml
-->
<mujoco model="pneumatic_muscle">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81" noslip_iterations="3"/>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .26 .28" rgb2=".32 .33 .35" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="4 4" reflectance=".1"/>
    <material name="frame" rgba=".55 .55 .6 1"/>
    <material name="load" rgba=".8 .35 .2 1"/>
    <material name="muscle" rgba=".85 .75 .45 1"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0.3 -0.6 0.9" dir="-0.3 0.6 -0.6" diffuse=".8 .8 .8"/>
    <geom name="floor" type="plane" size="0.4 0.4 0.01" material="grid" contype="0" conaffinity="0"/>
    <geom name="frame_top" type="box" pos="0 0 0.62" size="0.08 0.04 0.01" material="frame" contype="0" conaffinity="0"/>
    <geom name="rail" type="box" pos="0 0.035 0.35" size="0.01 0.005 0.27" material="frame" contype="0" conaffinity="0"/>
    <site name="muscle_origin" pos="0 0 0.61" size="0.008"/>
    <camera name="front" pos="0 -0.9 0.4" xyaxes="1 0 0 0 0.2 1"/>
    <camera name="close" pos="0 -0.35 0.32" xyaxes="1 0 0 0 0.1 1"/>

    <body name="load" pos="0 0 0.30">
      <joint name="slider" type="slide" axis="0 0 1" range="-0.01 0.05" limited="true"
             frictionloss="2" damping="5" solreffriction="0.002 1" solimpfriction="0.9999 0.9999 0.001 0.5 2"
             solreflimit="0.002 1"/>
      <geom name="load_mass" type="cylinder" size="0.03 0.03" mass="0.829" material="load" contype="0" conaffinity="0"/>
      <site name="muscle_insertion" pos="0 0 0.03" size="0.008"/>
    </body>
  </worldbody>

  <tendon>
    <spatial name="muscle_path" width="0.012" material="muscle">
      <site site="muscle_origin"/>
      <site site="muscle_insertion"/>
    </spatial>
  </tendon>

  <actuator>
    <general name="muscle" joint="slider" gaintype="affine" biastype="affine"
             gainprm="7.1975e-4 5.703e-2 1.245e-4" biasprm="-103.36 -15010 -52.08"
             ctrllimited="true" ctrlrange="0 600000"/>
  </actuator>

  <sensor>
    <jointpos name="contraction" joint="slider"/>
    <jointvel name="contraction_velocity" joint="slider"/>
    <actuatorfrc name="muscle_force" actuator="muscle"/>
  </sensor>
</mujoco>
