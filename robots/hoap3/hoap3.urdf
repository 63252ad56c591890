<?xml version="1.0"?>
<!--
  HOAP-3 (Fujitsu) kinematics and mass properties for motionspec.
  Transcribed from the project's HOAP-3 facts file, which collects these public sources:
    urdf: github.com/chili-epfl/hoap3_description @ 935bf50766bdc49fe4bf9c0fd6228405e1b07eda, hoap3.urdf
    rest_posture: github.com/chili-epfl/hoap3_description @ 935bf50766bdc49fe4bf9c0fd6228405e1b07eda, zeros.yaml
    structure: github.com/chili-epfl/hoap3_description @ 935bf50766bdc49fe4bf9c0fd6228405e1b07eda, structure.xml
    mass_sheet: github.com/miguelgfierro/hoap3_dynamics @ f0210fc6fc8e0e4e40042c733392d6c298581194, development/share/HOAP-3 MassProperty.xls
    mass_m_file: github.com/miguelgfierro/hoap3_dynamics @ f0210fc6fc8e0e4e40042c733392d6c298581194, development/src/mass_prop_HOAP.m
    foot_sl: github.com/mmmatjaz/SL-hoap3 @ 14fd731c3b3a9e2113514f80ea9765f86330e2f4, root/hoap3/include/SL_user.h
    foot_mc: github.com/jrl-umi3218/mc-hoap3 @ bed296d8165400379532b70e2fa68f8ef8e30bf7, etc/LIPMWalking/hoap3.yaml
    openrave: github.com/miguelgfierro/hoap3_movement_simulation @ 58ce12f6faf585122b4edcb34372f7cf5bbd001d, Models/hoap3.robot.xml
    paper: Lengagne, Ramdani, Fraisse, IROS 2009
  Frames and joints follow the urdf source (re-rooted at WAIST). Masses, CoMs and inertia
  tensors come from the mass sheet: inertia about the CoM, axes parallel to the link frame;
  tensor entries as printed (ixy = printed (1,2) entry).
  Corrections and choices (see the facts file):
    - CHEST CoM corrected to the re-rooted CHEST frame (the urdf source kept the value of the
      old CHEST frame, 35 mm behind and 125 mm above the waist pitch axis);
    - CHEST mass 3.26 kg: load case CPU + wireless LAN + battery on (heaviest);
    - wrist and hand links carry no mass (lumped into the forearm, as the mass sheet does);
    - frame-only links and H_TILT (mass 0, no tensor) have no <inertial>;
    - R_SOLE / L_SOLE are added: z-up sole frames (x forward, y left, z up) at the sole
      centre, derived from R_FOOT / L_FOOT (which are x up, y right, z forward);
    - no visuals or collisions; actuator limits are assumptions, marked ASSUMED.
-->
<robot name="hoap3">
  <link name="base_link"/>  <!-- frame only -->
  <link name="CHEST">
    <!-- load case: CPU, wireless LAN and battery on (3.26 kg); CoM corrected -->
    <inertial>
      <origin xyz="-0.084489 0.000892912 0.0841741" rpy="0 0 0"/>
      <mass value="3.26"/>
      <inertia ixx="0.0121947" ixy="0.000295479" ixz="0.000684001" iyy="0.0175644" iyz="0.000145795" izz="0.0156708"/>
    </inertial>
  </link>
  <link name="H_PAN">
    <inertial>
      <origin xyz="0.00539731 -0.00158067 0.0564034" rpy="0 0 0"/>
      <mass value="0.071"/>
      <inertia ixx="6.90569e-05" ixy="1.08546e-06" ixz="-9.83691e-06" iyy="6.41244e-05" iyz="5.08942e-06" izz="3.33541e-05"/>
    </inertial>
  </link>
  <link name="H_TILT"/>  <!-- mass 0 in the sources, no inertia -->
  <link name="H_ROLL">
    <inertial>
      <origin xyz="-0.00103952 -0.00517985 1.82267e-05" rpy="0 0 0"/>
      <mass value="0.412"/>
      <inertia ixx="0.000552356" ixy="7.77318e-06" ixz="3.17868e-06" iyy="0.00073214" iyz="4.57784e-07" izz="0.000682132"/>
    </inertial>
  </link>
  <link name="HEAD"/>  <!-- frame only -->
  <link name="EYE"/>  <!-- frame only -->
  <link name="REYE"/>  <!-- frame only -->
  <link name="LEYE"/>  <!-- frame only -->
  <link name="R_SFE">
    <inertial>
      <origin xyz="8.28367e-05 0.00666808 0.00634824" rpy="0 0 0"/>
      <mass value="0.21"/>
      <inertia ixx="8.66688e-05" ixy="6.58521e-08" ixz="-5.21141e-07" iyy="6.69963e-05" iyz="3.24962e-06" izz="7.29623e-05"/>
    </inertial>
  </link>
  <link name="R_SAA">
    <inertial>
      <origin xyz="-0.00065756 -0.0463848 -0.00377395" rpy="0 0 0"/>
      <mass value="0.234"/>
      <inertia ixx="0.000190208" ixy="4.38002e-06" ixz="-1.91098e-07" iyy="9.55647e-05" iyz="1.0948e-05" izz="0.000166913"/>
    </inertial>
  </link>
  <link name="R_SHR">
    <inertial>
      <origin xyz="-0.00272189 -0.00160245 -0.00220452" rpy="0 0 0"/>
      <mass value="0.1965"/>
      <inertia ixx="6.49972e-05" ixy="-1.21159e-07" ixz="1.21288e-06" iyy="5.29142e-05" iyz="6.02001e-07" izz="6.80659e-05"/>
    </inertial>
  </link>
  <link name="R_EB">
    <inertial>
      <origin xyz="0.00100237 0.0664225 -0.000615512" rpy="0 0 0"/>
      <mass value="0.216"/>
      <inertia ixx="0.000360567" ixy="-4.53239e-07" ixz="8.95113e-07" iyy="0.000103381" iyz="2.20497e-05" izz="0.000336596"/>
    </inertial>
  </link>
  <link name="R_WR"/>  <!-- ASSUMED: no mass, wrist and hand lumped into the forearm (mass sheet) -->
  <link name="R_HAND"/>  <!-- ASSUMED: no mass, wrist and hand lumped into the forearm (mass sheet) -->
  <link name="L_SFE">
    <inertial>
      <origin xyz="-3.64197e-05 0.00664174 -0.00634825" rpy="0 0 0"/>
      <mass value="0.21"/>
      <inertia ixx="8.6676e-05" ixy="8.54331e-08" ixz="2.13651e-07" iyy="6.69975e-05" iyz="-3.1487e-06" izz="7.29706e-05"/>
    </inertial>
  </link>
  <link name="L_SAA">
    <inertial>
      <origin xyz="0.000747218 -0.0463619 -0.00377403" rpy="0 0 0"/>
      <mass value="0.234"/>
      <inertia ixx="0.000190701" ixy="-4.53865e-06" ixz="4.72738e-07" iyy="9.55349e-05" iyz="1.08196e-05" izz="0.000167377"/>
    </inertial>
  </link>
  <link name="L_SHR">
    <inertial>
      <origin xyz="-0.00270991 0.00160227 -0.00209019" rpy="0 0 0"/>
      <mass value="0.1965"/>
      <inertia ixx="6.51094e-05" ixy="1.24947e-07" ixz="1.66316e-06" iyy="5.30426e-05" iyz="-5.66321e-07" izz="6.81049e-05"/>
    </inertial>
  </link>
  <link name="L_EB">
    <inertial>
      <origin xyz="0.000962091 0.0664766 0.000558629" rpy="0 0 0"/>
      <mass value="0.216"/>
      <inertia ixx="0.00035907" ixy="-7.34962e-07" ixz="-7.2663e-07" iyy="0.000103303" iyz="-2.22301e-05" izz="0.000335228"/>
    </inertial>
  </link>
  <link name="L_WR"/>  <!-- ASSUMED: no mass, wrist and hand lumped into the forearm (mass sheet) -->
  <link name="L_HAND"/>  <!-- ASSUMED: no mass, wrist and hand lumped into the forearm (mass sheet) -->
  <link name="R_LR">
    <inertial>
      <origin xyz="-0.003015 -0.0022399 0.0335846" rpy="0 0 0"/>
      <mass value="0.0587"/>
      <inertia ixx="5.98251e-05" ixy="4.07692e-07" ixz="5.70458e-06" iyy="4.32046e-05" iyz="-2.93763e-06" izz="2.95761e-05"/>
    </inertial>
  </link>
  <link name="R_LAA">
    <inertial>
      <origin xyz="-0.00272697 0.00113482 0.0023778" rpy="0 0 0"/>
      <mass value="0.21"/>
      <inertia ixx="6.94143e-05" ixy="-8.93597e-07" ixz="4.50011e-07" iyy="5.87096e-05" iyz="5.13879e-07" izz="5.47365e-05"/>
    </inertial>
  </link>
  <link name="R_LFE">
    <inertial>
      <origin xyz="-0.0698208 0.00616508 -0.00326392" rpy="0 0 0"/>
      <mass value="0.519"/>
      <inertia ixx="0.000333437" ixy="-1.0466e-05" ixz="2.86176e-05" iyy="0.000715435" iyz="-1.85334e-05" izz="0.000669659"/>
    </inertial>
  </link>
  <link name="R_KN">
    <inertial>
      <origin xyz="-0.0508521 0.00536785 -0.0046975" rpy="0 0 0"/>
      <mass value="0.328"/>
      <inertia ixx="0.000214004" ixy="-2.63054e-05" ixz="-1.52711e-05" iyy="0.000334738" iyz="-9.48167e-06" izz="0.000273483"/>
    </inertial>
  </link>
  <link name="R_AFE">
    <inertial>
      <origin xyz="0.00293669 0.00366853 -0.00133746" rpy="0 0 0"/>
      <mass value="0.195"/>
      <inertia ixx="6.35459e-05" ixy="2.9698e-07" ixz="-5.8574e-07" iyy="5.2975e-05" iyz="-9.54911e-07" izz="5.27906e-05"/>
    </inertial>
  </link>
  <link name="R_AAA">
    <inertial>
      <origin xyz="-0.0292236 0.00324167 0.00827642" rpy="0 0 0"/>
      <mass value="0.154"/>
      <inertia ixx="0.000219262" ixy="3.30179e-06" ixz="1.63411e-05" iyy="0.00017831" iyz="-3.47988e-06" izz="8.20349e-05"/>
    </inertial>
  </link>
  <link name="R_FOOT"/>  <!-- frame only -->
  <link name="L_LR">
    <inertial>
      <origin xyz="0.00300449 -0.00225088 0.0335846" rpy="0 0 0"/>
      <mass value="0.0587"/>
      <inertia ixx="5.98222e-05" ixy="-3.85905e-07" ixz="-5.71594e-06" iyy="4.32083e-05" iyz="-2.91155e-06" izz="2.95769e-05"/>
    </inertial>
  </link>
  <link name="L_LAA">
    <inertial>
      <origin xyz="-0.00271179 -0.00124723 0.00238665" rpy="0 0 0"/>
      <mass value="0.21"/>
      <inertia ixx="6.93238e-05" ixy="5.11967e-07" ixz="4.43105e-07" iyy="5.85697e-05" iyz="-6.18331e-07" izz="5.45564e-05"/>
    </inertial>
  </link>
  <link name="L_LFE">
    <inertial>
      <origin xyz="-0.0699224 0.00627642 0.00331502" rpy="0 0 0"/>
      <mass value="0.519"/>
      <inertia ixx="0.000333124" ixy="-1.04299e-05" ixz="-2.93471e-05" iyy="0.000714361" iyz="2.11288e-05" izz="0.000669044"/>
    </inertial>
  </link>
  <link name="L_KN">
    <inertial>
      <origin xyz="-0.0508386 0.00537031 0.00487773" rpy="0 0 0"/>
      <mass value="0.328"/>
      <inertia ixx="0.000210989" ixy="-2.62826e-05" ixz="1.58357e-05" iyy="0.000331772" iyz="8.60718e-06" izz="0.000273517"/>
    </inertial>
  </link>
  <link name="L_AFE">
    <inertial>
      <origin xyz="0.00292057 0.00369219 0.00119731" rpy="0 0 0"/>
      <mass value="0.195"/>
      <inertia ixx="6.35542e-05" ixy="2.67585e-07" ixz="8.6738e-07" iyy="5.3146e-05" iyz="8.92463e-07" izz="5.26905e-05"/>
    </inertial>
  </link>
  <link name="L_AAA">
    <inertial>
      <origin xyz="-0.0292236 -0.0033462 0.00827642" rpy="0 0 0"/>
      <mass value="0.154"/>
      <inertia ixx="0.000219156" ixy="-2.72205e-06" ixz="1.63411e-05" iyy="0.00017831" iyz="2.84694e-06" izz="8.19287e-05"/>
    </inertial>
  </link>
  <link name="L_FOOT"/>  <!-- frame only -->
  <link name="WAIST">
    <inertial>
      <origin xyz="-0.0322707 0.0111375 -0.000329172" rpy="0 0 0"/>
      <mass value="0.417"/>
      <inertia ixx="0.000660777" ixy="6.74647e-06" ixz="4.93444e-06" iyy="0.000642117" iyz="-1.51777e-06" izz="0.000170178"/>
    </inertial>
  </link>
  <link name="R_SOLE"/>  <!-- z-up sole frame at the sole centre (added) -->
  <link name="L_SOLE"/>  <!-- z-up sole frame at the sole centre (added) -->
  <joint name="base_link_WAIST_joint" type="fixed">
    <parent link="base_link"/>
    <child link="WAIST"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 0.0 0.0"/>
  </joint>
  <joint name="WAIST_CHEST_joint" type="revolute">
    <parent link="WAIST"/>
    <child link="CHEST"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <!-- ASSUMED: effort 1.5 N m = OpenRAVE model waist_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="0.0" upper="0.610865238198" effort="1.5" velocity="6.0"/>
  </joint>
  <joint name="CHEST_H_PAN_joint" type="revolute">
    <parent link="CHEST"/>
    <child link="H_PAN"/>
    <origin xyz="-0.035 0.0 0.125" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m and velocity 6.0 rad/s, no source at all (head values chosen like the arms); manufacturer limits not found -->
    <limit lower="-1.0471975512" upper="1.0471975512" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="H_PAN_H_TILT_joint" type="revolute">
    <parent link="H_PAN"/>
    <child link="H_TILT"/>
    <origin xyz="0.015 0.0 0.103" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <!-- ASSUMED: effort 3.0 N m and velocity 6.0 rad/s, no source at all (head values chosen like the arms); manufacturer limits not found -->
    <limit lower="-0.785398163397" upper="0.261799387799" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="H_TILT_H_ROLL_joint" type="revolute">
    <parent link="H_TILT"/>
    <child link="H_ROLL"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="-1.0 0.0 0.0"/>
    <!-- ASSUMED: effort 3.0 N m and velocity 6.0 rad/s, no source at all (head values chosen like the arms); manufacturer limits not found -->
    <limit lower="-0.261799387799" upper="0.261799387799" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="H_ROLL_HEAD_joint" type="fixed">
    <parent link="H_ROLL"/>
    <child link="HEAD"/>
    <origin xyz="0.0 -0.07 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="H_ROLL_EYE_joint" type="fixed">
    <parent link="H_ROLL"/>
    <child link="EYE"/>
    <origin xyz="0.06 0.004 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="H_ROLL_REYE_joint" type="fixed">
    <parent link="H_ROLL"/>
    <child link="REYE"/>
    <origin xyz="0.05 0.004 -0.03" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="H_ROLL_LEYE_joint" type="fixed">
    <parent link="H_ROLL"/>
    <child link="LEYE"/>
    <origin xyz="0.05 0.004 0.03" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="CHEST_R_SFE_joint" type="revolute">
    <parent link="CHEST"/>
    <child link="R_SFE"/>
    <origin xyz="-0.035 -0.111 0.125" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.57079632679" upper="2.44346095279" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_SFE_R_SAA_joint" type="revolute">
    <parent link="R_SFE"/>
    <child link="R_SAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.57079632679" upper="0.0" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_SAA_R_SHR_joint" type="revolute">
    <parent link="R_SAA"/>
    <child link="R_SHR"/>
    <origin xyz="0.0 -0.111 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.57079632679" upper="1.57079632679" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_SHR_R_EB_joint" type="revolute">
    <parent link="R_SHR"/>
    <child link="R_EB"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-2.00712863979" upper="0.0" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_EB_R_WR_joint" type="revolute">
    <parent link="R_EB"/>
    <child link="R_WR"/>
    <origin xyz="0.0 0.0478 0.0" rpy="1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.0471975512" upper="1.0471975512" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_WR_R_HAND_joint" type="fixed">
    <parent link="R_WR"/>
    <child link="R_HAND"/>
    <origin xyz="0.0 0.0 -0.055" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="CHEST_L_SFE_joint" type="revolute">
    <parent link="CHEST"/>
    <child link="L_SFE"/>
    <origin xyz="-0.035 0.111 0.125" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.57079632679" upper="2.44346095279" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_SFE_L_SAA_joint" type="revolute">
    <parent link="L_SFE"/>
    <child link="L_SAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="0.0" upper="1.57079632679" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_SAA_L_SHR_joint" type="revolute">
    <parent link="L_SAA"/>
    <child link="L_SHR"/>
    <origin xyz="0.0 -0.111 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.58824961931" upper="1.58824961931" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_SHR_L_EB_joint" type="revolute">
    <parent link="L_SHR"/>
    <child link="L_EB"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-2.00712863979" upper="0.0" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_EB_L_WR_joint" type="revolute">
    <parent link="L_EB"/>
    <child link="L_WR"/>
    <origin xyz="0.0 0.0478 0.0" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = OpenRAVE model arm_maxtorque (provenance not stated); velocity 6.0 rad/s assumed as for the legs; manufacturer limits not found -->
    <limit lower="-1.57079632679" upper="1.57079632679" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_WR_L_HAND_joint" type="fixed">
    <parent link="L_WR"/>
    <child link="L_HAND"/>
    <origin xyz="0.0 0.0 0.055" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="WAIST_R_LR_joint" type="revolute">
    <parent link="WAIST"/>
    <child link="R_LR"/>
    <origin xyz="-0.035 -0.055 0.039" rpy="-1.57079632679 1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.hip_yaw (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-1.57079632679" upper="0.523598775598" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_LR_R_LAA_joint" type="revolute">
    <parent link="R_LR"/>
    <child link="R_LAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.hip_roll (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-0.523598775598" upper="0.349065850399" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="R_LAA_R_LFE_joint" type="revolute">
    <parent link="R_LAA"/>
    <child link="R_LFE"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.hip_pitch (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-1.3962634016" upper="1.2217304764" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_LFE_R_KN_joint" type="revolute">
    <parent link="R_LFE"/>
    <child link="R_KN"/>
    <origin xyz="-0.105 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.knee (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="0.0872664625997" upper="2.26892802759" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="R_KN_R_AFE_joint" type="revolute">
    <parent link="R_KN"/>
    <child link="R_AFE"/>
    <origin xyz="-0.105 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.ankle_pitch (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-1.0471975512" upper="1.0471975512" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="R_AFE_R_AAA_joint" type="revolute">
    <parent link="R_AFE"/>
    <child link="R_AAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.ankle_roll (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-0.436332312999" upper="0.436332312999" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="R_AAA_R_FOOT_joint" type="fixed">
    <parent link="R_AAA"/>
    <child link="R_FOOT"/>
    <origin xyz="-0.04 0.005 0.014" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="WAIST_L_LR_joint" type="revolute">
    <parent link="WAIST"/>
    <child link="L_LR"/>
    <origin xyz="-0.035 -0.055 -0.039" rpy="-1.57079632679 1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.hip_yaw (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-0.523598775598" upper="1.57079632679" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_LR_L_LAA_joint" type="revolute">
    <parent link="L_LR"/>
    <child link="L_LAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 -1.57079632679 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.hip_roll (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-0.349065850399" upper="0.523598775598" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="L_LAA_L_LFE_joint" type="revolute">
    <parent link="L_LAA"/>
    <child link="L_LFE"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.hip_pitch (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-1.3962634016" upper="1.2217304764" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_LFE_L_KN_joint" type="revolute">
    <parent link="L_LFE"/>
    <child link="L_KN"/>
    <origin xyz="-0.105 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.knee (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="0.0872664625997" upper="2.26892802759" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="L_KN_L_AFE_joint" type="revolute">
    <parent link="L_KN"/>
    <child link="L_AFE"/>
    <origin xyz="-0.105 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 4.5 N m = project_assumptions.leg_torque_limits_Nm.ankle_pitch (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-1.0471975512" upper="1.0471975512" effort="4.5" velocity="6.0"/>
  </joint>
  <joint name="L_AFE_L_AAA_joint" type="revolute">
    <parent link="L_AFE"/>
    <child link="L_AAA"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.57079632679 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <!-- ASSUMED: effort 3.0 N m = project_assumptions.leg_torque_limits_Nm.ankle_roll (OpenRAVE model hoap3_movement_simulation, provenance not stated); velocity 6.0 rad/s = project_assumptions.leg_velocity_limit_rad_s; the manufacturer limits were not found -->
    <limit lower="-0.436332312999" upper="0.436332312999" effort="3.0" velocity="6.0"/>
  </joint>
  <joint name="L_AAA_L_FOOT_joint" type="fixed">
    <parent link="L_AAA"/>
    <child link="L_FOOT"/>
    <origin xyz="-0.04 -0.005 0.014" rpy="0.0 0.0 0.0"/>
  </joint>
  <!-- DERIVED (not in the sources): rotation from R_FOOT (x up, y right, z forward) to z-up -->
  <joint name="R_FOOT_R_SOLE_joint" type="fixed">
    <parent link="R_FOOT"/>
    <child link="R_SOLE"/>
    <origin xyz="0.0 0.0 0.0" rpy="3.14159265359 -1.57079632679 0.0"/>
  </joint>
  <!-- DERIVED (not in the sources): rotation from L_FOOT (x up, y right, z forward) to z-up -->
  <joint name="L_FOOT_L_SOLE_joint" type="fixed">
    <parent link="L_FOOT"/>
    <child link="L_SOLE"/>
    <origin xyz="0.0 0.0 0.0" rpy="3.14159265359 -1.57079632679 0.0"/>
  </joint>
</robot>
