# hsc run ... --ros-args --params-file examples/ros2/hsc_params.yaml
# ROS 2 parameters of the node `hsc`: every --ros2-config option is the parameter <section>.<key>,
# and these win over the file's values (docs/ros2.md, "ROS 2 parameters, remaps and a parameters file").
hsc:
  ros__parameters:
    arm_a:
      horizon: 0.1
    device:
      clutch_button: 0
      gripper_button: 1
