<?xml version="1.0"?>
<!-- A tiny two-legged robot for the spec loader tests: names only matter here. -->
<robot name="mini">
  <link name="WAIST"/>
  <link name="CHEST"/>
  <link name="R_THIGH"/>
  <link name="R_SHIN"/>
  <link name="R_SOLE"/>
  <link name="L_THIGH"/>
  <link name="L_SHIN"/>
  <link name="L_SOLE"/>
  <joint name="WAIST_CHEST_joint" type="revolute">
    <parent link="WAIST"/><child link="CHEST"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="2" velocity="5"/>
  </joint>
  <joint name="R_HIP_joint" type="revolute">
    <parent link="WAIST"/><child link="R_THIGH"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="3" velocity="6"/>
  </joint>
  <joint name="R_KNEE_joint" type="revolute">
    <parent link="R_THIGH"/><child link="R_SHIN"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="4" velocity="6"/>
  </joint>
  <joint name="R_SOLE_joint" type="fixed">
    <parent link="R_SHIN"/><child link="R_SOLE"/>
  </joint>
  <joint name="L_HIP_joint" type="revolute">
    <parent link="WAIST"/><child link="L_THIGH"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="3" velocity="6"/>
  </joint>
  <joint name="L_KNEE_joint" type="revolute">
    <parent link="L_THIGH"/><child link="L_SHIN"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="2.5" effort="4" velocity="6"/>
  </joint>
  <joint name="L_SOLE_joint" type="fixed">
    <parent link="L_SHIN"/><child link="L_SOLE"/>
  </joint>
</robot>
