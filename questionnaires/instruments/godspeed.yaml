# The Godspeed questionnaire series (Godspeed I-V), after
#   Bartneck, C., Kulić, D., Croft, E., & Zoghbi, S. (2009). Measurement instruments for the
#   anthropomorphism, animacy, likeability, perceived intelligence, and perceived safety of
#   robots. International Journal of Social Robotics, 1(1), 71-81.
#   https://doi.org/10.1007/s12369-008-0001-3
# Five subscales of 5-point semantic differentials: anthropomorphism (5 items), animacy (6),
# likeability (5), perceived intelligence (5) and perceived safety (3), with the published
# anchor pairs, the left (negative) pole at 1.
#
# Scoring (the `scoring: mean` field of each subscale): a subscale's score is the mean of its
# coded items, 1..5, higher meaning more anthropomorphic, animate, likeable, intelligent, or a
# calmer (safer-feeling) participant. Reverse-coded (x' = min + max - x = 6 - x): only
# perceived-safety-3, "Quiescent - Surprised", whose calm pole is on the left where the other
# two perceived-safety pairs have it on the right; coded so that higher is always calmer.
# No composite: the five measure separate concepts, each with its own reliability, and the
# series defines no total score. "Artificial - Lifelike" belongs to both anthropomorphism and
# animacy in the published series; it is asked once per subscale, as there. The items are
# listed in the published grouping; a study may present them in another order.
#
# German: navstudy's own translation (not the published or a validated German version); a lab
# that reports German scores should say so, or use a validated translation.
id: godspeed
version: "1.0"
languages: [en, de]
title:
  en: Godspeed questionnaire
  de: Godspeed-Fragebogen
source: >-
  Bartneck, C., Kulić, D., Croft, E., & Zoghbi, S. (2009). Measurement instruments for the
  anthropomorphism, animacy, likeability, perceived intelligence, and perceived safety of
  robots. International Journal of Social Robotics, 1(1), 71-81.
  https://doi.org/10.1007/s12369-008-0001-3
translation: >-
  German texts: navstudy's own translation, not a validated German version of the Godspeed
  series.
scale:
  min: 1
  max: 5
items:
  - id: anthropomorphism-1
    kind: semantic_differential
    anchors: {low: {en: Fake, de: Unecht}, high: {en: Natural, de: Natürlich}}
  - id: anthropomorphism-2
    kind: semantic_differential
    anchors: {low: {en: Machinelike, de: Maschinenähnlich}, high: {en: Humanlike, de: Menschenähnlich}}
  - id: anthropomorphism-3
    kind: semantic_differential
    anchors: {low: {en: Unconscious, de: Ohne Bewusstsein}, high: {en: Conscious, de: Mit Bewusstsein}}
  - id: anthropomorphism-4
    kind: semantic_differential
    anchors: {low: {en: Artificial, de: Künstlich}, high: {en: Lifelike, de: Lebensecht}}
  - id: anthropomorphism-5
    kind: semantic_differential
    anchors: {low: {en: Moving rigidly, de: Sich steif bewegend}, high: {en: Moving elegantly, de: Sich elegant bewegend}}
  - id: animacy-1
    kind: semantic_differential
    anchors: {low: {en: Dead, de: Tot}, high: {en: Alive, de: Lebendig}}
  - id: animacy-2
    kind: semantic_differential
    anchors: {low: {en: Stagnant, de: Träge}, high: {en: Lively, de: Lebhaft}}
  - id: animacy-3
    kind: semantic_differential
    anchors: {low: {en: Mechanical, de: Mechanisch}, high: {en: Organic, de: Organisch}}
  - id: animacy-4
    kind: semantic_differential
    anchors: {low: {en: Artificial, de: Künstlich}, high: {en: Lifelike, de: Lebensecht}}
  - id: animacy-5
    kind: semantic_differential
    anchors: {low: {en: Inert, de: Reglos}, high: {en: Interactive, de: Interaktiv}}
  - id: animacy-6
    kind: semantic_differential
    anchors: {low: {en: Apathetic, de: Teilnahmslos}, high: {en: Responsive, de: Reaktionsfähig}}
  - id: likeability-1
    kind: semantic_differential
    anchors: {low: {en: Dislike, de: Mag ich nicht}, high: {en: Like, de: Mag ich}}
  - id: likeability-2
    kind: semantic_differential
    anchors: {low: {en: Unfriendly, de: Unfreundlich}, high: {en: Friendly, de: Freundlich}}
  - id: likeability-3
    kind: semantic_differential
    anchors: {low: {en: Unkind, de: Unliebenswürdig}, high: {en: Kind, de: Liebenswürdig}}
  - id: likeability-4
    kind: semantic_differential
    anchors: {low: {en: Unpleasant, de: Unangenehm}, high: {en: Pleasant, de: Angenehm}}
  - id: likeability-5
    kind: semantic_differential
    anchors: {low: {en: Awful, de: Furchtbar}, high: {en: Nice, de: Nett}}
  - id: perceived-intelligence-1
    kind: semantic_differential
    anchors: {low: {en: Incompetent, de: Inkompetent}, high: {en: Competent, de: Kompetent}}
  - id: perceived-intelligence-2
    kind: semantic_differential
    anchors: {low: {en: Ignorant, de: Unwissend}, high: {en: Knowledgeable, de: Sachkundig}}
  - id: perceived-intelligence-3
    kind: semantic_differential
    anchors: {low: {en: Irresponsible, de: Verantwortungslos}, high: {en: Responsible, de: Verantwortungsbewusst}}
  - id: perceived-intelligence-4
    kind: semantic_differential
    anchors: {low: {en: Unintelligent, de: Unintelligent}, high: {en: Intelligent, de: Intelligent}}
  - id: perceived-intelligence-5
    kind: semantic_differential
    anchors: {low: {en: Foolish, de: Töricht}, high: {en: Sensible, de: Vernünftig}}
  - id: perceived-safety-1
    kind: semantic_differential
    anchors: {low: {en: Anxious, de: Ängstlich}, high: {en: Relaxed, de: Entspannt}}
  - id: perceived-safety-2
    kind: semantic_differential
    anchors: {low: {en: Agitated, de: Aufgewühlt}, high: {en: Calm, de: Ruhig}}
  - id: perceived-safety-3
    kind: semantic_differential
    anchors: {low: {en: Quiescent, de: Gelassen}, high: {en: Surprised, de: Überrascht}}
    reversed: true  # the calm pole is on the left: see the header
subscales:
  - id: anthropomorphism
    title: {en: Anthropomorphism, de: Anthropomorphismus}
    scoring: mean
    instructions:
      en: Please rate your impression of the robot on these scales.
      de: Bitte bewerten Sie Ihren Eindruck von dem Roboter auf diesen Skalen.
    items: [anthropomorphism-1, anthropomorphism-2, anthropomorphism-3, anthropomorphism-4, anthropomorphism-5]
  - id: animacy
    title: {en: Animacy, de: Belebtheit}
    scoring: mean
    instructions:
      en: Please rate your impression of the robot on these scales.
      de: Bitte bewerten Sie Ihren Eindruck von dem Roboter auf diesen Skalen.
    items: [animacy-1, animacy-2, animacy-3, animacy-4, animacy-5, animacy-6]
  - id: likeability
    title: {en: Likeability, de: Sympathie}
    scoring: mean
    instructions:
      en: Please rate your impression of the robot on these scales.
      de: Bitte bewerten Sie Ihren Eindruck von dem Roboter auf diesen Skalen.
    items: [likeability-1, likeability-2, likeability-3, likeability-4, likeability-5]
  - id: perceived-intelligence
    title: {en: Perceived intelligence, de: Wahrgenommene Intelligenz}
    scoring: mean
    instructions:
      en: Please rate your impression of the robot on these scales.
      de: Bitte bewerten Sie Ihren Eindruck von dem Roboter auf diesen Skalen.
    items: [perceived-intelligence-1, perceived-intelligence-2, perceived-intelligence-3, perceived-intelligence-4, perceived-intelligence-5]
  - id: perceived-safety
    title: {en: Perceived safety, de: Wahrgenommene Sicherheit}
    scoring: mean
    instructions:
      en: Please rate your emotional state on these scales.
      de: Bitte bewerten Sie Ihren emotionalen Zustand auf diesen Skalen.
    items: [perceived-safety-1, perceived-safety-2, perceived-safety-3]
