"""Robot and object models (installed as ``pb_pursuit.urdf``): tello.urdf, target_box.urdf and their meshes."""
