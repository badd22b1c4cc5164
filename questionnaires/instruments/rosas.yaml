# The Robotic Social Attributes Scale (RoSAS), after
#   Carpinella, C. M., Wyman, A. B., Perez, M. A., & Stroessner, S. J. (2017). The Robotic
#   Social Attributes Scale (RoSAS): Development and validation. Proceedings of the 2017
#   ACM/IEEE International Conference on Human-Robot Interaction (HRI '17), 254-262.
#   https://doi.org/10.1145/2909824.3020208
# Three subscales of six attributes each: warmth, competence and discomfort, each rated on a
# 9-point scale from 1 "definitely not associated" to 9 "definitely associated".
#
# Scoring (the `scoring: mean` field of each subscale): a subscale's score is the mean of its
# six items, 1..9. No item is reverse-coded: each subscale is scored in its own direction, so
# a higher discomfort score means more discomfort (worse), unlike warmth and competence. No
# composite: the three are separate dimensions and are reported separately.
# The instruction is worded after the published one, with "the robot" as what is rated.
#
# German: navstudy's own translation (not a validated German version); a lab that reports
# German scores should say so, or use a validated translation.
id: rosas
version: "1.0"
languages: [en, de]
title:
  en: Robotic Social Attributes Scale (RoSAS)
  de: Robotic Social Attributes Scale (RoSAS)
source: >-
  Carpinella, C. M., Wyman, A. B., Perez, M. A., & Stroessner, S. J. (2017). The Robotic Social
  Attributes Scale (RoSAS): Development and validation. Proceedings of the 2017 ACM/IEEE
  International Conference on Human-Robot Interaction, 254-262.
  https://doi.org/10.1145/2909824.3020208
translation: >-
  German texts: navstudy's own translation, not a validated German version of the RoSAS.
instructions:
  en: Using the scale provided, how closely are the words below associated with the robot?
  de: Wie eng verbinden Sie die folgenden Wörter mit dem Roboter? Bitte nutzen Sie die Skala.
scale:
  min: 1
  max: 9
  labels:
    1: {en: Definitely not associated, de: Definitiv nicht damit verbunden}
    9: {en: Definitely associated, de: Definitiv damit verbunden}
items:
  - id: feeling
    text: {en: Feeling, de: Fühlend}
  - id: happy
    text: {en: Happy, de: Glücklich}
  - id: organic
    text: {en: Organic, de: Organisch}
  - id: compassionate
    text: {en: Compassionate, de: Mitfühlend}
  - id: social
    text: {en: Social, de: Sozial}
  - id: emotional
    text: {en: Emotional, de: Emotional}
  - id: capable
    text: {en: Capable, de: Fähig}
  - id: responsive
    text: {en: Responsive, de: Reaktionsfähig}
  - id: interactive
    text: {en: Interactive, de: Interaktiv}
  - id: reliable
    text: {en: Reliable, de: Zuverlässig}
  - id: competent
    text: {en: Competent, de: Kompetent}
  - id: knowledgeable
    text: {en: Knowledgeable, de: Sachkundig}
  - id: scary
    text: {en: Scary, de: Beängstigend}
  - id: strange
    text: {en: Strange, de: Seltsam}
  - id: awkward
    text: {en: Awkward, de: Unbeholfen}
  - id: dangerous
    text: {en: Dangerous, de: Gefährlich}
  - id: awful
    text: {en: Awful, de: Furchtbar}
  - id: aggressive
    text: {en: Aggressive, de: Aggressiv}
subscales:
  - id: warmth
    title: {en: Warmth, de: Wärme}
    scoring: mean
    items: [feeling, happy, organic, compassionate, social, emotional]
  - id: competence
    title: {en: Competence, de: Kompetenz}
    scoring: mean
    items: [capable, responsive, interactive, reliable, competent, knowledgeable]
  - id: discomfort
    title: {en: Discomfort, de: Unbehagen}
    scoring: mean
    items: [scary, strange, awkward, dangerous, awful, aggressive]
