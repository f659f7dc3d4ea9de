<!--
  HRP-2 lower limbs: a simplified HRP-2 (Kaneko et al., "Humanoid robot HRP-2", ICRA 2004)
  made only of its legs, as in Budhiraja, Carpentier & Mansard, ICRA 2019, section V.
  This one file is read by MuJoCo (mujoco.MjModel / MjSpec) and by Pinocchio
  (pin.buildModelFromMJCF: the free joint becomes a free-flyer, each site a frame).
  The floor and the actuators are added at load time by envs/robot.py; nothing else is.

  Units: SI (m, kg, rad, N m). Frames: x forward, y left, z up; at q = 0 the legs are straight.

  Values and their sources
  - Total mass 58 kg: HRP-2 published figure (Kaneko 2004, Table I).
  - Upper body (chest, arms, head, batteries) lumped onto the waist: 39.4 kg, so that
    waist + 2 legs = 58 kg. Leg segment masses are estimates scaled from HRP-2's
    published total and the leg-segment ratios of a 58 kg human-sized biped.
  - Kinematics: the HRP-2 leg geometry of the JRL walking pattern generator,
    github.com/jrl-umi3218/jrl-walkgen, file src/data/HRP2Specificities.xml (commit c5ac395;
    its <Waist> and <Legs> entries): hip joints 0.06 m left/right of the waist centre (WaistToHip), the knee
    0.035 m further out than the hip (HipLength 0 -/+0.035 0: a lateral offset of the thigh),
    thigh 0.30 m (FemurLength), shank 0.30 m (TibiaLength), ankle 0.105 m above the sole
    (<Feet> SizeZ; also the force sensor's -0.105 m offset under the ankle in
    github.com/stack-of-tasks/sot-hrp2, src/dynamic_graph/sot/hrp2/hrp2.py). So in
    half-sitting the ankles and the sole centres are 0.095 m left/right of the waist centre,
    0.19 m apart: the 0.14 m wide soles stand 5 cm apart.
  - Sole 0.23 m x 0.14 m, its centre directly below the ankle. The same
    HRP2Specificities.xml gives 0.2172 m x 0.138 m with the ankle above the sole centre
    (AnklePosition 0.1086 0.069 = half the size, measured from a sole corner; another version
    of the file, commit 1939252, has 0.059 0.0933, its legs as here); the box here is
    kept 13 mm longer and 2 mm wider (its size is the planner's support rectangle,
    envs.robot.SOLE_HALF_SIZE), so clearances computed with it are lower bounds.
  - Joint order and names as on HRP-2: xLEG_JOINT0..5 = hip yaw, hip roll, hip pitch,
    knee, ankle pitch, ankle roll.
  - Joint ranges (rad): estimates within HRP-2's published ranges.
  - Torque limits (N m), stored as actuatorfrcrange and read by envs/robot.py:
    hip yaw 80, hip roll 200, hip pitch 250, knee 300, ankle pitch 200, ankle roll 120
    (estimates, above the ~150-250 N m peak torques a 58 kg biped needs to walk slowly).
  - Armature 0.05 kg m^2 on every joint: estimate of the reflected rotor inertia of
    HRP-2's harmonic drives; Pinocchio reads it too (model.armature), so both agree.
  - Inertias: solid-cylinder / box estimates from the segment masses and sizes; the thigh's
    CoM lies on the line from the hip to the (offset) knee.
  - Keyframe "half_sitting": HRP-2's half-sitting posture (hip pitch -0.4538,
    knee 0.8727, ankle pitch -0.4189, others 0); base height puts the soles on z = 0.

  Collisions (contype / conaffinity bits; the floor, added by envs/robot.py, has 1 / 2):
  - every robot geom collides with the floor (contype has bit 2, the floor's conaffinity);
  - the right leg's geoms (class "rleg": thigh, shank, ankle, sole) collide with the left
    leg's (class "lleg") through bits 4 and 8: right contype 2|4, conaffinity 1|8; left
    contype 2|8, conaffinity 1|4. Geoms of one leg never collide with each other, and the
    waist and torso collide with the floor only.
-->
<mujoco model="hrp2_legs">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <joint limited="true" damping="0" armature="0.05"/>
    <geom contype="2" conaffinity="1" rgba="0.75 0.75 0.8 1" friction="1.0 0.02 0.001"/>
    <default class="rleg">
      <geom contype="6" conaffinity="9"/>
      <default class="rsole">
        <geom type="box" size="0.115 0.07 0.005" rgba="0.2 0.2 0.25 1" condim="3"/>
      </default>
    </default>
    <default class="lleg">
      <geom contype="10" conaffinity="5"/>
      <default class="lsole">
        <geom type="box" size="0.115 0.07 0.005" rgba="0.2 0.2 0.25 1" condim="3"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="BODY" pos="0 0 0.6487">
      <freejoint name="root"/>
      <!-- upper body lumped here: chest, arms, head (estimate of its CoM and inertia) -->
      <inertial pos="0 0 0.18" mass="39.4" diaginertia="1.60 1.35 0.55"/>
      <geom name="waist" type="box" size="0.09 0.13 0.06" pos="0 0 0.04"/>
      <geom name="torso" type="box" size="0.11 0.16 0.16" pos="0 0 0.26" rgba="0.85 0.85 0.9 1"/>
      <site name="waist" pos="0 0 0" size="0.01"/>

      <!-- right leg -->
      <body name="RLEG_LINK0" pos="0 -0.06 0">
        <joint name="RLEG_JOINT0" actuatorfrcrange="-80 80" axis="0 0 1" range="-0.785 0.524"/>
        <inertial pos="0 0 -0.02" mass="0.6" diaginertia="0.0008 0.0008 0.0006"/>
        <body name="RLEG_LINK1" pos="0 0 0">
          <joint name="RLEG_JOINT1" actuatorfrcrange="-200 200" axis="1 0 0" range="-0.610 0.349"/>
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0015 0.0015 0.0012"/>
          <body name="RLEG_LINK2" pos="0 0 0">
            <joint name="RLEG_JOINT2" actuatorfrcrange="-250 250" axis="0 1 0" range="-2.182 0.733"/>
            <inertial pos="0 -0.015 -0.13" mass="3.7" diaginertia="0.031 0.031 0.0065"/>
            <geom name="RLEG_thigh" class="rleg" type="capsule" fromto="0 -0.0035 -0.03 0 -0.0315 -0.27" size="0.055"/>
            <body name="RLEG_LINK3" pos="0 -0.035 -0.30">
              <joint name="RLEG_JOINT3" actuatorfrcrange="-300 300" axis="0 1 0" range="-0.035 2.618"/>
              <inertial pos="0 0 -0.14" mass="2.6" diaginertia="0.021 0.021 0.0035"/>
              <geom name="RLEG_shank" class="rleg" type="capsule" fromto="0 0 -0.03 0 0 -0.27" size="0.045"/>
              <body name="RLEG_LINK4" pos="0 0 -0.30">
                <joint name="RLEG_JOINT4" actuatorfrcrange="-200 200" axis="0 1 0" range="-1.309 0.733"/>
                <inertial pos="0 0 0" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
                <body name="RLEG_LINK5" pos="0 0 0">
                  <joint name="RLEG_JOINT5" actuatorfrcrange="-120 120" axis="1 0 0" range="-0.349 0.611"/>
                  <inertial pos="0 0 -0.07" mass="1.1" diaginertia="0.0022 0.0058 0.0070"/>
                  <geom name="RLEG_ankle" class="rleg" type="box" size="0.05 0.04 0.03" pos="0 0 -0.06"/>
                  <geom name="RLEG_sole" class="rsole" pos="0 0 -0.100"/>
                  <site name="RLEG_SOLE" pos="0 0 -0.105" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- left leg: mirror image of the right leg about the sagittal plane -->
      <body name="LLEG_LINK0" pos="0 0.06 0">
        <joint name="LLEG_JOINT0" actuatorfrcrange="-80 80" axis="0 0 1" range="-0.524 0.785"/>
        <inertial pos="0 0 -0.02" mass="0.6" diaginertia="0.0008 0.0008 0.0006"/>
        <body name="LLEG_LINK1" pos="0 0 0">
          <joint name="LLEG_JOINT1" actuatorfrcrange="-200 200" axis="1 0 0" range="-0.349 0.610"/>
          <inertial pos="0 0 0" mass="1.0" diaginertia="0.0015 0.0015 0.0012"/>
          <body name="LLEG_LINK2" pos="0 0 0">
            <joint name="LLEG_JOINT2" actuatorfrcrange="-250 250" axis="0 1 0" range="-2.182 0.733"/>
            <inertial pos="0 0.015 -0.13" mass="3.7" diaginertia="0.031 0.031 0.0065"/>
            <geom name="LLEG_thigh" class="lleg" type="capsule" fromto="0 0.0035 -0.03 0 0.0315 -0.27" size="0.055"/>
            <body name="LLEG_LINK3" pos="0 0.035 -0.30">
              <joint name="LLEG_JOINT3" actuatorfrcrange="-300 300" axis="0 1 0" range="-0.035 2.618"/>
              <inertial pos="0 0 -0.14" mass="2.6" diaginertia="0.021 0.021 0.0035"/>
              <geom name="LLEG_shank" class="lleg" type="capsule" fromto="0 0 -0.03 0 0 -0.27" size="0.045"/>
              <body name="LLEG_LINK4" pos="0 0 -0.30">
                <joint name="LLEG_JOINT4" actuatorfrcrange="-200 200" axis="0 1 0" range="-1.309 0.733"/>
                <inertial pos="0 0 0" mass="0.3" diaginertia="0.0003 0.0003 0.0003"/>
                <body name="LLEG_LINK5" pos="0 0 0">
                  <joint name="LLEG_JOINT5" actuatorfrcrange="-120 120" axis="1 0 0" range="-0.611 0.349"/>
                  <inertial pos="0 0 -0.07" mass="1.1" diaginertia="0.0022 0.0058 0.0070"/>
                  <geom name="LLEG_ankle" class="lleg" type="box" size="0.05 0.04 0.03" pos="0 0 -0.06"/>
                  <geom name="LLEG_sole" class="lsole" pos="0 0 -0.100"/>
                  <site name="LLEG_SOLE" pos="0 0 -0.105" size="0.01"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <keyframe>
    <!-- qpos: base xyz, base quaternion (w x y z), RLEG_JOINT0..5, LLEG_JOINT0..5 -->
    <key name="half_sitting"
         qpos="0 0 0.6487 1 0 0 0  0 0 -0.4538 0.8727 -0.4189 0  0 0 -0.4538 0.8727 -0.4189 0"/>
  </keyframe>
</mujoco>
