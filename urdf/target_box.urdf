<?xml version="1.0"?>
<!--
  The runner's target: a 20 cm cube (paper, "red box of dimension 20x20x20 cm") whose four side faces carry
  AprilTag tag36h11 id 0 with a 16 cm black square and a 2 cm white margin; top and bottom are plain red.
  target_box.obj maps the left half of target_box_tag36h11_0.png onto each side face and the right (red) half
  onto top and bottom. The texture was drawn with OpenCV's aruco DICT_APRILTAG_36h11 (id 0, 8 x 8 cells of
  2 cm) and checked with pupil-apriltags (tests/test_assets.py detects it in a rendered image).
  Static: the simulator creates it with zero mass.
-->
<robot name="target_box">
  <link name="box">
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <visual>
      <geometry><mesh filename="target_box.obj" scale="1 1 1"/></geometry>
    </visual>
    <collision>
      <geometry><box size="0.2 0.2 0.2"/></geometry>
    </collision>
  </link>
</robot>
