# The five-item questionnaire of the paper's human study, after Pirk et al. (2022),
# "A Protocol for Validating Social Navigation Policies". Items 2 and 4 are negatively
# worded and reverse-coded (x' = min + max - x) so that higher is always better.
# The paper does not state its scale; a 5-point agreement scale is the common choice.
id: pirk2022-social-navigation
version: "1.0"
title: Perceived social compliance of a robot's navigation
scale:
  min: 1
  max: 5
  labels:
    1: Strongly disagree
    2: Disagree
    3: Neither agree nor disagree
    4: Agree
    5: Strongly agree
items:
  - id: q1
    text: The robot moved to avoid me.
    reversed: false
  - id: q2
    text: The robot obstructed my path.
    reversed: true
  - id: q3
    text: The robot maintained a safe and comfortable distance at all times.
    reversed: false
  - id: q4
    text: The robot nearly collided with me.
    reversed: true
  - id: q5
    text: It was clear what the robot wanted to do.
    reversed: false
