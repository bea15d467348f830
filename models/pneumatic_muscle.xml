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
  Visual-only elements (no mass, no contact, no degree of freedom; the dynamics are
  bit-identical without them): end-stop blocks and a scale beside the load, a pointer site on
  the load, and the mocap body reference_ghost, which pm_mujoco.rig_view moves to the
  reference position in each rendered frame (it widens the muscle tendon with the pressure).
  These numbers are pinned to pm_mujoco/params.py by tests/test_model.py; pm_mujoco rewrites
  them from its parameter objects when it loads this file, so this file is the default plant
  and loads on its own in MuJoCo's viewer:  python -m mujoco.viewer --mjcf=models/pneumatic_muscle.xml
-->
<mujoco model="pneumatic_muscle">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81" noslip_iterations="3"/>

  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient=".25 .25 .25" diffuse=".4 .4 .4"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1=".42 .47 .55" rgb2=".08 .09 .11" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .26 .28" rgb2=".32 .33 .35" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="4 4" reflectance=".1"/>
    <material name="frame" rgba=".55 .55 .6 1"/>
    <material name="load" rgba=".8 .35 .2 1"/>
    <material name="muscle" rgba=".85 .75 .45 1"/>
    <material name="stop" rgba=".75 .1 .1 1"/>
    <material name="scale" rgba=".85 .85 .85 1"/>
    <material name="ghost" rgba=".2 .9 .3 .45"/>
    <material name="ghost_pointer" rgba=".2 .9 .3 1"/>
  </asset>

  <worldbody>
    <light name="key_light" pos="0.3 -0.6 0.9" dir="-0.3 0.6 -0.6" diffuse=".8 .8 .8"/>
    <geom name="floor" type="plane" size="0.4 0.4 0.01" material="grid" contype="0" conaffinity="0"/>
    <geom name="frame_top" type="box" pos="0 0 0.62" size="0.08 0.04 0.01" material="frame" contype="0" conaffinity="0"/>
    <geom name="rail" type="box" pos="0 0.035 0.35" size="0.01 0.005 0.27" material="frame" contype="0" conaffinity="0"/>
    <site name="muscle_origin" pos="0 0 0.61" size="0.008"/>
    <camera name="front" pos="0 -0.9 0.4" xyaxes="1 0 0 0 0.2 1"/>
    <camera name="close" pos="0 -0.35 0.32" xyaxes="1 0 0 0 0.1 1"/>
    <camera name="rig" pos="0.02 -0.52 0.44" xyaxes="1 0 0 0 0 1"/>
    <!-- end stops at x = -10 mm and +50 mm: where the pointer on the load meets a block -->
    <geom name="end_stop_low" type="box" pos="0.05 0 0.2865" size="0.016 0.008 0.0035" material="stop"
          contype="0" conaffinity="0"/>
    <geom name="end_stop_high" type="box" pos="0.05 0 0.3535" size="0.016 0.008 0.0035" material="stop"
          contype="0" conaffinity="0"/>
    <geom name="scale" type="box" pos="0.068 0.006 0.32" size="0.0015 0.0015 0.03" material="scale"
          contype="0" conaffinity="0"/>

    <body name="load" pos="0 0 0.30">
      <joint name="slider" type="slide" axis="0 0 1" range="-0.01 0.05" limited="true"
             frictionloss="2" damping="5" solreffriction="0.002 1" solimpfriction="0.9999 0.9999 0.001 0.5 2"
             solreflimit="0.002 1"/>
      <geom name="load_mass" type="cylinder" size="0.03 0.03" mass="0.829" material="load" contype="0" conaffinity="0"/>
      <site name="muscle_insertion" pos="0 0 0.03" size="0.008"/>
      <site name="pointer" type="box" pos="0.045 0 0" size="0.016 0.004 0.0012" material="scale"/>
    </body>

    <body name="reference_ghost" mocap="true" pos="0 0 0.30">
      <geom name="ghost_load" type="cylinder" pos="0 0 0.0305" size="0.038 0.0008" material="ghost" contype="0"
            conaffinity="0" mass="0"/>
      <geom name="ghost_pointer" type="box" pos="0.045 0 0" size="0.018 0.005 0.0012" material="ghost_pointer"
            contype="0" conaffinity="0" mass="0"/>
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
