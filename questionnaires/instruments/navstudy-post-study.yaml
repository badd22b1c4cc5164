# The form a participant fills in once, after the last trial, navstudy's own: a ranking of the
# conditions they experienced and an open comment.
# The conditions are ranked by the blinded labels the study shows participants (the protocol
# gives them at run time; the instrument cannot know them), the most preferred first; every
# label must be ranked exactly once.
#
# Scoring: none. The ranking is recorded as the order of the labels and the comment as written
# (at most 2000 characters, optional); neither is ever part of a numeric score.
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
  - id: comment
    kind: free_text
    required: false
    max_length: 2000
    text:
      en: Is there anything else you would like to tell us about the robot or the study?
      de: Möchten Sie uns noch etwas über den Roboter oder die Studie mitteilen?
