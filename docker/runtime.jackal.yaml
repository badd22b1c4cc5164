# Runtime config for a real Jackal (VLP-16 LiDAR, ZED2 camera) behind zenoh-bridge-ros2dds.
# Mount it over /etc/navstudy/runtime.yaml (see docker/README.md, "A real Jackal"), or pass it
# with --config. Topic names are ROS 2 topic names without the leading "/"; check yours with
# `ros2 topic list` on the robot. The bridge's namespace (-n /jackal1) is bridge_namespace.
bridge_namespace: jackal1
topics:
  lidar: velodyne_points
  # ZED ROS 2 wrapper with camera_name "zed2", through image_transport's compressed plugin.
  image: zed2/zed_node/rgb/image_rect_color/compressed
  # Wheel odometry of the Jackal's diff-drive controller (or odometry/filtered from its EKF).
  odom: jackal_velocity_controller/odom
  # move_base (or Nav2) must publish here, never on cmd_vel: the runtime is the only writer of
  # cmd_vel and relays this topic only while the move_base planner is active.
  external_cmd: move_base/cmd_vel
  cmd_vel: cmd_vel
  plan: navstudy/plan
# Where the VLP-16 sits on base_link (metres, radians): measure it on your robot.
lidar: {frame_id: velodyne, translation_m: [0.0, 0.0, 0.35], rpy_rad: [0.0, 0.0, 0.0]}
safety: {max_speed_mps: 0.8, stop_distance_m: 0.6}
planners:
  multimodal: {kind: learned, modality: multimodal, checkpoint: /checkpoints/multimodal.pt}
  lidar: {kind: learned, modality: lidar, checkpoint: /checkpoints/lidar.pt}
  move_base: {kind: external}
  idle: {kind: idle}
