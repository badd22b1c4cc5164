# navstudy runtime configuration (navstudy runtime --config FILE). Every field is optional and
# shown here with its default, except `planners`, which shows a lab set-up. Unknown fields are
# refused; errors name the field. Units: metres, seconds, radians.

# The robot wire (navstudy runtime --ros overrides it): ros2dds (a ROS 2 robot behind
# zenoh-bridge-ros2dds), rmw_zenoh (ROS 2 nodes on rmw_zenoh, no bridge) or ros1 (a ROS 1 robot
# behind zenoh-bridge-ros1). Control-plane keys navstudy/<robot>/... are the same on every wire.
ros: ros2dds
ros_domain: 0                 # rmw_zenoh: the robots' ROS_DOMAIN_ID, 0 .. 232 (--ros-domain)

# The robot's namespace: with "bot1" the runtime reads /bot1/velodyne_points and writes
# /bot1/cmd_vel: on ros2dds the bridge's namespace (keys bot1/cmd_vel), on ros1 the bridge's
# --bridge_namespace (keys <type>/<md5>/bot1/cmd_vel; empty means the bridge's default "*"), on
# rmw_zenoh the ROS namespace of the topics (keys <domain>/bot1/cmd_vel/<type>/<hash>).
bridge_namespace: ""

topics:                       # ROS topic names without the leading "/"
  lidar: velodyne_points      # sensor_msgs/PointCloud2, subscribed
  image: image_raw/compressed # sensor_msgs/CompressedImage (JPEG/PNG), subscribed
  odom: odom                  # nav_msgs/Odometry, subscribed
  external_cmd: move_base/cmd_vel  # geometry_msgs/Twist, relayed by `external` planners
  cmd_vel: cmd_vel            # geometry_msgs/Twist, published every control tick
  plan: navstudy/plan         # nav_msgs/Path (base_link), published when a planner has waypoints

control_rate_hz: 10           # 1 .. 20
status_rate_hz: 5             # navstudy/<robot>/status

safety:                       # applied to every planner's command
  max_speed_mps: 1.0
  max_angular_speed_radps: 1.5
  max_accel_mps2: 1.0         # speeding up only; slowing down and stops are never delayed
  max_angular_accel_radps2: 3.0
  stop_distance_m: 0.5        # obstacle corridor length ahead of the robot's front edge
  robot_half_width_m: 0.3
  robot_front_m: 0.25         # base_link to the front edge
  watchdog_s: 0.3             # zero command when LiDAR or odometry is older than this
  goal_tolerance_m: 0.3       # trial ends with goal_reached within this distance
  obstacle_min_height_m: 0.05 # points between these heights (base frame) are obstacles
  obstacle_max_height_m: 2.0
  obstacle_range_m: 6.0
  event_interval_s: 1.0       # at most one safety_stop event per rule in this interval
  service_loss_s: 2.0         # a running trial ends (service_lost) once the study service's
                              # liveliness token navstudy/service has been gone this long

lidar:                        # the LiDAR's mount on base_link (the simulator uses the same)
  frame_id: velodyne
  translation_m: [0.0, 0.0, 0.35]
  rpy_rad: [0.0, 0.0, 0.0]

# The complete planner list when given (the default list is multimodal, lidar, rgb without
# checkpoints, classical, external, idle). Names are free; kinds:
#   learned:   checkpoint (relative paths are relative to this file), modality (multimodal,
#              lidar or rgb; defaults to the planner's name), seed (for --allow-untrained),
#              local_goal_m (2.5: the model gets the goal's direction at most this far away)
#   classical: dynamic-window planner; max_speed_mps, horizon_s, window_s, speed_samples,
#              turn_samples, clearance_margin_m, heading_weight, clearance_weight,
#              progress_weight
#   external:  relays `topic` (default topics.external_cmd) while it is the active planner
#   idle:      never moves; the planner active at start unless initial_planner names another
planners:
  multimodal: {kind: learned, checkpoint: checkpoints/multimodal.pt}
  lidar: {kind: learned, checkpoint: checkpoints/lidar.pt}
  move_base: {kind: classical, max_speed_mps: 0.8}
  external: {kind: external}
  idle: {kind: idle}
