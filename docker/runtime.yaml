# Runtime config of the compose stack (policy_runtime/node/config.py has every field and its
# default). Topic names are the simulator's, which are those of a Jackal behind
# zenoh-bridge-ros2dds without a namespace; runtime.jackal.yaml is the real robot's version.
# Planner names are those of protocols/frontal-approach.yaml.
bridge_namespace: ""
topics:
  lidar: velodyne_points
  image: image_raw/compressed
  odom: odom
  external_cmd: move_base/cmd_vel
  cmd_vel: cmd_vel
  plan: navstudy/plan
planners:
  multimodal: {kind: learned, modality: multimodal, checkpoint: /checkpoints/multimodal.pt}
  lidar: {kind: learned, modality: lidar, checkpoint: /checkpoints/lidar.pt}
  rgb: {kind: learned, modality: rgb, checkpoint: /checkpoints/rgb.pt}
  # The simulator has no move_base: the study's classical baseline is the built-in planner here.
  move_base: {kind: classical, max_speed_mps: 0.7}
  idle: {kind: idle}
