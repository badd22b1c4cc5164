# The form a participant fills in once, after the last trial, navstudy's own: a ranking of the
# conditions they experienced, what mattered to them in it, how comfortable they felt overall,
# and an open comment.
# The conditions are ranked by the blinded labels the study shows participants (the protocol
# gives them at run time; the instrument cannot know them), the most preferred first; every
# label must be ranked exactly once.
#
# Scoring: none. The ranking is recorded as the order of the labels, the reasons as the codes
# chosen (optional), the overall comfort as a point of 0..100 (a visual-analogue line; stored
# with the form's ratings in forms.csv) and the comment as written (at most 2000 characters,
# optional); none of them is part of the per-trial analysis.
#
# German: navstudy's own translation.
id: navstudy-post-study
version: "1.0"
languages: [en, de]
title:
  en: After the study
  de: Nach der Studie
translation: German texts are navstudy's own translation.
items:
  - id: condition-ranking
    kind: ranking
    rank: conditions
    text:
      en: >-
        Please rank the robot behaviours you experienced, from the one you liked best (first)
        to the one you liked least (last).
      de: >-
        Bitte ordnen Sie die Verhaltensweisen des Roboters, die Sie erlebt haben, von der, die
        Ihnen am besten gefallen hat (zuerst), bis zu der, die Ihnen am wenigsten gefallen hat
        (zuletzt).
  - id: ranking-reasons
    kind: multiple_choice
    required: false
    text:
      en: What mattered to you when you ranked them? Choose all that apply.
      de: Was war Ihnen bei der Reihenfolge wichtig? Wählen Sie alles Zutreffende.
    options:
      - {code: distance, label: {en: How much distance it kept, de: Wie viel Abstand er hielt}}
      - {code: speed, label: {en: How fast it moved, de: Wie schnell er sich bewegte}}
      - code: predictability
        label:
          en: Whether I could tell what it would do
          de: Ob ich vorhersehen konnte, was er tun würde
      - {code: giving-way, label: {en: Whether it gave way to me, de: Ob er mir ausgewichen ist}}
      - {code: other, label: {en: Something else, de: Etwas anderes}}
  - id: overall-comfort
    kind: visual_analogue
    anchors:
      low: {en: Not at all comfortable, de: Überhaupt nicht wohl}
      high: {en: Completely comfortable, de: Völlig wohl}
    text:
      en: Overall, how comfortable did you feel walking near the robot?
      de: Wie wohl haben Sie sich insgesamt gefühlt, als Sie in der Nähe des Roboters gingen?
  - id: comment
    kind: free_text
    required: false
    max_length: 2000
    text:
      en: Is there anything else you would like to tell us about the robot or the study?
      de: Möchten Sie uns noch etwas über den Roboter oder die Studie mitteilen?
