<!--
  Barrett WAM 7-DOF arm with a simple two-finger hand shape: the single source of truth for MuJoCo,
  pinocchio (pin.buildModelFromMJCF) and the capsule collision geometry.

  Authored by the Chekhov project from published numbers; no other model file was copied.
  Source ids:
    LB  = BarrettTechnology/libbarrett config/wam7w.conf (kinematics; dynamics "Sept 2008")
    LBM = Barrett WAM User Manual, appendix B (official joint ranges)
    JHU = jhu-lcsr/barrett_model components.urdf.xacro (base-plate-to-shoulder offset, J7 range)
    ORV = openrave wam7.kinbody.xml (base-plate-to-shoulder offset cross-check)
    SRL = SimuRLacra barrett_wam MAX_TORQUE (actuator torque limits), SRL MuJoCo model (frictionloss)

  Frames and kinematics
    * Standard DH, T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); (alpha, a, d) from LB:
        i  alpha    a [m]    d [m]
        1  -pi/2    0        0
        2  +pi/2    0        0
        3  -pi/2    0.045    0.55
        4  +pi/2   -0.045    0
        5  -pi/2    0        0.30
        6  +pi/2    0        0
        7  -pi/2    0        0.0609   then LB "toolplate" alpha = +pi/2, so the net alpha_7 is 0
    * Body linkN is DH frame N: pos = (a_N, 0, d_N) and quat = Rx(alpha_N) in the parent's frame; joint jN
      turns about z_(N-1), written in linkN coordinates: axis (0, sin alpha_N, cos alpha_N), through the
      parent's origin. link7 includes the tool-plate rotation (net alpha 0), so its frame is the flange frame:
      origin on the output face, z out of the flange along the J7 axis.
    * Joint zero is the DH zero: at q = 0 the arm points straight up and the flange frame is aligned with
      wam_base.
    * wam_base is the bottom face of the base plate (the mount). Shoulder (DH frame 0, where the J1 and J2
      axes meet) is 0.346 m above it (JHU base_yaw_joint origin z; ORV wam0 offset -0.346).
      Flange at q = 0: 0.346 + 0.55 + 0.30 + 0.0609 = 1.2569 m above the base plate.
    * Mount (our choice): base plate on a table top at world z = 0.75 m, yaw 0, arm facing +x; the flange is
      then at z = 2.0069 m at q = 0. The scene may move it (load_robot edits wam_base's pos/quat). The world
      holds no table or obstacles; the scene adds them.
    * wam_mount is an empty identity body around wam_base: pinocchio 4.1's MJCF parser drops the pose of
      the outermost body, so the mount pose must sit one level down to reach pinocchio.
    * Sites: flange = link7 origin; tool = grasp point 0.13 m beyond the flange along its z axis, between
      the finger capsules (our choice). Both sites sit on link7 rather than in the hand body: pinocchio 4.1
      misplaces sites of a jointless child body when the parent's joint has a pos offset.

  Joints
    * Ranges: LBM official, except J7 = +-2.95 rad (JHU, pulled in from +-3.0 for safety). J4 keeps the LBM
      upper limit 3.1 rad, so libbarrett's home pose J4 = 3.14 is clamped to 3.1 (chekhov_app.robot HOME_Q).
      These equal chekhov_app/robot/limits.py defaults (a test asserts it).
    * damping: our choice, 1.0 N m s/rad on J1-J4 and 0.1 on J5-J7. JHU uses 5.5 / 0.5, but paired with
      its 0.2-0.5 rad/s velocity limits; at the ORV velocity limits we plan with (up to 4.19 rad/s) those
      values would spend 29 % of J3's and 42 % of J5/J6's torque on damping alone. The manual's
      "backdrivability > 95 %" also points to little viscous loss. frictionloss: SRL (0.1 N m).
    * armature: not published anywhere we found; our choice (0.01 kg m^2 on J1-J4, 0.001 on J5-J7) for
      numerical conditioning of the light distal joints. It enters M(q) in both MuJoCo and pinocchio.

  Inertials (LB "From inertial specifications Sept 2008", SI units, DH link frame N, tensor about the COM)
    * mass, COM and the FULL inertia tensor, including the off-diagonal terms, which LB states explicitly.
      fullinertia order is Ixx Iyy Izz Ixy Ixz Iyz.
    * link7: LB's tensor has Izz = 2 Ixx (a disk about z) and COM z = -3.4 mm, which only fits a frame with
      z on the J7 axis, i.e. the frame after the tool plate rotation; we therefore put it in the flange frame.
    * The hand carries no mass: none of our sources gives a hand inertial. wam_base and wam_mount are fixed
      and massless (pinocchio needs an explicit inertial on every body once inertiafromgeom is false).

  Actuators: motors act_j1..act_j7, gear 1, ctrlrange = SRL MAX_TORQUE (150, 125, 40, 60, 5, 5, 2) N m,
  which equals Limits.torque defaults.

  Collision geometry (our own hand-sized approximation; capsule radii chosen for looks, no source)
    * Every geom is named <body>_<part>. Arm geoms contype=1 conaffinity=2: the arm never self-collides in
      MuJoCo but touches obstacles/floor given contype=2 conaffinity=1.
    * Geoms carry no mass (inertiafromgeom="false"); all dynamics come from the inertials above.
    * Radii: shoulder housing 0.09, shoulder knuckle 0.07, upper arm 0.05, elbow knuckle 0.05, forearm 0.04,
      wrist 0.045 / 0.04, flange 0.035, fingers 0.012 m. Upper arm + forearm = 0.09 m = the distance
      between their axes when J4 folds to pi (2 x 0.045 elbow offset), so the folded home pose stays clear.
    * Checked (tests/robot/test_model.py): no contact between links two or more apart at q = 0 and at
      HOME_Q, nor between the upper arm and the shoulder housing over the whole J2 range; over uniform
      random configurations ~2.6 % have such a contact (hand against upper arm or base when folded).
-->
<mujoco model="wam7">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <geom contype="1" conaffinity="2" condim="3" rgba="0.78 0.80 0.83 1"/>
    <site size="0.01" rgba="1 0.3 0.1 1"/>
  </default>

  <worldbody>
    <body name="wam_mount">
      <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
      <body name="wam_base" pos="0 0 0.75">
        <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
        <geom name="wam_base_plate" type="box" size="0.12 0.12 0.01" pos="0 0 0.01"/>
        <geom name="wam_base_housing" type="cylinder" size="0.09 0.05" pos="0 0 0.07"/>

        <body name="link1" pos="0 0 0.346" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <inertial pos="-0.00443 0.12189 -0.00066" mass="10.7677"
                    fullinertia="0.13488033 0.11328369 0.0904633 -0.00213041 -0.00012485 0.00068555"/>
          <joint name="j1" pos="0 0 0" axis="0 -1 0" range="-2.6 2.6" damping="1.0" armature="0.01" frictionloss="0.1"/>
          <!-- shoulder housing around the J1 axis, below the shoulder (link1 y points down at q = 0) -->
          <geom name="link1_housing" type="capsule" fromto="0 0.22 0  0 0.155 0" size="0.09"/>

          <body name="link2" pos="0 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <inertial pos="-0.00237 0.03106 0.01542" mass="3.8749"
                      fullinertia="0.02140958 0.01377875 0.01558906 0.00027172 0.00002461 -0.0018192"/>
            <joint name="j2" pos="0 0 0" axis="0 1 0" range="-2.0 2.0" damping="1.0" armature="0.01" frictionloss="0.1"/>
            <!-- shoulder pitch knuckle along the J2 axis -->
            <geom name="link2_shoulder" type="capsule" fromto="0 -0.06 0  0 0.06 0" size="0.07"/>

            <body name="link3" pos="0.045 0 0.55" quat="0.7071067811865476 -0.7071067811865476 0 0">
              <inertial pos="-0.03826 0.20751 0.00003" mass="1.8023"
                        fullinertia="0.05911077 0.0032455 0.05927043 -0.00249612 0.00000738 -0.00001767"/>
              <joint name="j3" pos="-0.045 0.55 0" axis="0 -1 0" range="-2.8 2.8" damping="1.0" armature="0.01" frictionloss="0.1"/>
              <!-- upper arm on the J3 axis (0.045 m behind this frame's origin), then the elbow knuckle on J4 -->
              <geom name="link3_upperarm" type="capsule" fromto="-0.045 0.45 0  -0.045 0.08 0" size="0.05"/>
              <geom name="link3_elbow" type="capsule" fromto="0 0 -0.04  0 0 0.04" size="0.05"/>

              <body name="link4" pos="-0.045 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                <inertial pos="0.00553408 0.00006822 0.11927695" mass="2.17266212"
                          fullinertia="0.01067491 0.01058659 0.00282036 0.00004503 -0.00135557 -0.00011002"/>
                <joint name="j4" pos="0.045 0 0" axis="0 1 0" range="-0.9 3.1" damping="1.0" armature="0.01" frictionloss="0.1"/>
                <!-- forearm on the J5 axis, from past the elbow knuckle to the wrist housing -->
                <geom name="link4_forearm" type="capsule" fromto="0 0 0.07  0 0 0.20" size="0.04"/>

                <body name="link5" pos="0 0 0.3" quat="0.7071067811865476 -0.7071067811865476 0 0">
                  <inertial pos="0.00005483 0.02886286 0.00148493" mass="0.35655692"
                            fullinertia="0.00037112 0.00019434 0.00038209 -0.00000008 -0.00000003 -0.00001613"/>
                  <joint name="j5" pos="0 0.3 0" axis="0 -1 0" range="-4.76 1.24" damping="0.1" armature="0.001" frictionloss="0.1"/>
                  <!-- wrist housing on the J5 axis, ending short of the wrist centre (this frame's origin) -->
                  <geom name="link5_wrist" type="capsule" fromto="0 0.09 0  0 0.05 0" size="0.045"/>

                  <body name="link6" pos="0 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <inertial pos="-0.00005923 -0.01686123 0.02419052" mass="0.40915886"
                              fullinertia="0.00054889 0.00023846 0.00045133 0.00000019 -0.0000001 -0.0000443"/>
                    <joint name="j6" pos="0 0 0" axis="0 1 0" range="-1.57 1.57" damping="0.1" armature="0.001" frictionloss="0.1"/>
                    <!-- wrist pitch knuckle on the J6 axis through the wrist centre -->
                    <geom name="link6_wrist" type="capsule" fromto="0 -0.03 0  0 0.03 0" size="0.04"/>

                    <body name="link7" pos="0 0 0.0609">
                      <inertial pos="0.00014836 0.00007252 -0.00335185" mass="0.0754827"
                                fullinertia="0.00003911 0.00003877 0.00007614 0.00000019 0 0"/>
                      <joint name="j7" pos="0 0 -0.0609" axis="0 0 1" range="-2.95 2.95" damping="0.1" armature="0.001" frictionloss="0.1"/>
                      <geom name="link7_flange" type="cylinder" size="0.035 0.008" pos="0 0 -0.008"/>
                      <site name="flange" pos="0 0 0"/>
                      <site name="tool" pos="0 0 0.13"/>

                      <body name="hand" pos="0 0 0">
                        <inertial pos="0 0 0" mass="0" diaginertia="0 0 0"/>
                        <!-- palm 0..0.08 m beyond the flange; fingers along z at y = +-0.04, tips at 0.167 m -->
                        <geom name="hand_palm" type="box" size="0.045 0.055 0.04" pos="0 0 0.04"/>
                        <geom name="hand_finger_a" type="capsule" fromto="0 0.04 0.08  0 0.04 0.155" size="0.012"/>
                        <geom name="hand_finger_b" type="capsule" fromto="0 -0.04 0.08  0 -0.04 0.155" size="0.012"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="act_j1" joint="j1" gear="1" ctrlrange="-150 150"/>
    <motor name="act_j2" joint="j2" gear="1" ctrlrange="-125 125"/>
    <motor name="act_j3" joint="j3" gear="1" ctrlrange="-40 40"/>
    <motor name="act_j4" joint="j4" gear="1" ctrlrange="-60 60"/>
    <motor name="act_j5" joint="j5" gear="1" ctrlrange="-5 5"/>
    <motor name="act_j6" joint="j6" gear="1" ctrlrange="-5 5"/>
    <motor name="act_j7" joint="j7" gear="1" ctrlrange="-2 2"/>
  </actuator>
</mujoco>
