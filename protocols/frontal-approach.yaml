# The human study of "A Study on Learning Social Robot Navigation with Multimodal Perception":
# a Jackal approaches people head-on; one person, then two people in three approaches.
# After every trial each participant answers the five-item questionnaire of Pirk et al. (2022).
slug: frontal-approach
title: Frontal approach with one and two people (multimodal vs LiDAR vs move_base)
robot_id: jackal1
seed: 20230915
goal_distance_m: 8.0
trial_timeout_s: 60
repetitions: 1
counterbalancing: williams
blinded: true
instrument: pirk2022-social-navigation
consent_form_version: "1.0"
planners:
  - name: multimodal
    kind: learned
    modality: multimodal
    checkpoint: checkpoints/multimodal.pt
  - name: lidar
    kind: learned
    modality: lidar
    checkpoint: checkpoints/lidar.pt
  # The paper's classical baseline. On a real robot the runtime relays move_base's own cmd_vel
  # (kind external); the demo's simulator has no move_base, and its runtime config maps this
  # name to the built-in dynamic-window planner instead.
  - name: move_base
    kind: external
  # The RGB-only planner is left out, as the paper did: deployed on the robot it drove
  # dangerously close to the participants, so it was excluded from the human study.
scenarios:
  - name: one_person
    approaches: [frontal]
  - name: two_person
    approaches: [direct, diverge, one_side]
