# SCAND study split for `navstudy reproduce` (the paper: 18 SCAND trials train, 8 test).
#
# TEMPLATE: the bag names below are PLACEHOLDERS. The paper does not list which SCAND trials it
# trained and tested on, so replace every REPLACE_... name with the name of one of your SCAND
# bags in the --bags folder (the file name; ".bag" may be left out). Print a fresh copy with
# `navstudy reproduce --split-template > my_split.yaml`.
#
# The test bags are in the order of the paper's figure "Test Loss on Eight SCAND rosbags",
# roughly from easy to difficult, and their tags follow the paper's text about it: the first
# test trial is "with traffic" on a wide walkway; the rest of the first row add "against
# traffic" crowds and a "sidewalk"; the second row adds "street crossing", "large
# group/crowd" and "narrow hallway". Put your own test bags' tags here (the paper's six, or
# others declared under `scenarios:`); the table groups the test bags by tag.

profile: scand-spot   # or scand-jackal, as `navstudy dataset build --profile`

# LiDAR pose in the robot's base frame, X Y Z (m) ROLL PITCH YAW (rad). Needed when the bags
# carry no /tf_static to read it from; uncomment and set it for your robot.
# extrinsics: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

# scenarios: [intersection]   # tags besides the paper's six, if your test bags need them

train:
  - REPLACE_train_01.bag
  - REPLACE_train_02.bag
  - REPLACE_train_03.bag
  - REPLACE_train_04.bag
  - REPLACE_train_05.bag
  - REPLACE_train_06.bag
  - REPLACE_train_07.bag
  - REPLACE_train_08.bag
  - REPLACE_train_09.bag
  - REPLACE_train_10.bag
  - REPLACE_train_11.bag
  - REPLACE_train_12.bag
  - REPLACE_train_13.bag
  - REPLACE_train_14.bag
  - REPLACE_train_15.bag
  - REPLACE_train_16.bag
  - REPLACE_train_17.bag
  - REPLACE_train_18.bag

test:
  - bag: REPLACE_test_01.bag
    tags: [with traffic]
  - bag: REPLACE_test_02.bag
    tags: [with traffic, against traffic]
  - bag: REPLACE_test_03.bag
    tags: [against traffic, sidewalk]
  - bag: REPLACE_test_04.bag
    tags: [with traffic, against traffic, sidewalk]
  - bag: REPLACE_test_05.bag
    tags: [sidewalk, street crossing]
  - bag: REPLACE_test_06.bag
    tags: [against traffic, street crossing, large group/crowd]
  - bag: REPLACE_test_07.bag
    tags: [large group/crowd, narrow hallway]
  - bag: REPLACE_test_08.bag
    tags: [against traffic, large group/crowd, narrow hallway]
