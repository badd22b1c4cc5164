# German texts for the paper's five items (pirk2022-social-navigation.yaml, which stays as
# published). navstudy's own translation, not a validated German version: a lab that reports
# German ratings should say so. Reverse-coding is the instrument's (items 2 and 4) and does
# not depend on the language.
instrument: pirk2022-social-navigation
language: de
translation: >-
  German texts: navstudy's own translation, not a validated German version of the items.
title: Wahrgenommene soziale Angemessenheit der Navigation eines Roboters
labels:
  1: Stimme überhaupt nicht zu
  2: Stimme nicht zu
  3: Weder noch
  4: Stimme zu
  5: Stimme voll und ganz zu
items:
  q1: Der Roboter ist mir ausgewichen.
  q2: Der Roboter hat mir den Weg versperrt.
  q3: Der Roboter hat jederzeit einen sicheren und angenehmen Abstand gehalten.
  q4: Der Roboter wäre fast mit mir zusammengestoßen.
  q5: Es war klar, was der Roboter vorhatte.
