# A short, non-identifying demographics form for studies of robot navigation, navstudy's own.
# Age is asked as a range and every question can be declined, so that no answer (or set of
# answers) singles out a participant; nothing here is scored. Gender may be self-described in a
# free text of at most 100 characters (optional). Handedness is asked because it can bias the
# side on which people pass an oncoming robot; prior experience because familiarity with robots
# changes how they are rated.
#
# Scoring: none. Every item is a choice or a free text, recorded as its option's code (or the
# text as written) and never part of a numeric score.
#
# German: navstudy's own translation.
id: navstudy-demographics
version: "1.0"
languages: [en, de]
title:
  en: About you
  de: Angaben zu Ihrer Person
translation: German texts are navstudy's own translation.
items:
  - id: age
    kind: single_choice
    text:
      en: How old are you?
      de: Wie alt sind Sie?
    options:
      - {code: 18-24, label: {en: 18-24 years, de: 18-24 Jahre}}
      - {code: 25-34, label: {en: 25-34 years, de: 25-34 Jahre}}
      - {code: 35-44, label: {en: 35-44 years, de: 35-44 Jahre}}
      - {code: 45-54, label: {en: 45-54 years, de: 45-54 Jahre}}
      - {code: 55-64, label: {en: 55-64 years, de: 55-64 Jahre}}
      - {code: 65-plus, label: {en: 65 years or older, de: 65 Jahre oder älter}}
      - {code: not-said, label: {en: Prefer not to say, de: Keine Angabe}}
  - id: gender
    kind: single_choice
    text:
      en: What is your gender?
      de: Welches Geschlecht haben Sie?
    options:
      - {code: woman, label: {en: Woman, de: Weiblich}}
      - {code: man, label: {en: Man, de: Männlich}}
      - {code: non-binary, label: {en: Non-binary, de: Nicht-binär}}
      - {code: self-described, label: {en: I describe myself (below), de: Ich beschreibe mich selbst (unten)}}
      - {code: not-said, label: {en: Prefer not to say, de: Keine Angabe}}
  - id: gender-self-description
    kind: free_text
    required: false
    max_length: 100
    text:
      en: "If you describe yourself: your gender, in your own words (optional)"
      de: "Falls Sie sich selbst beschreiben: Ihr Geschlecht in Ihren eigenen Worten (freiwillig)"
  - id: handedness
    kind: single_choice
    text:
      en: Which is your dominant hand?
      de: Welche ist Ihre dominante Hand?
    options:
      - {code: right, label: {en: Right, de: Rechts}}
      - {code: left, label: {en: Left, de: Links}}
      - {code: both, label: {en: Both equally, de: Beide gleich}}
      - {code: not-said, label: {en: Prefer not to say, de: Keine Angabe}}
  - id: robot-experience
    kind: single_choice
    text:
      en: How often have you interacted with robots before this study?
      de: Wie oft hatten Sie vor dieser Studie mit Robotern zu tun?
    options:
      - {code: never, label: {en: Never, de: Nie}}
      - {code: rarely, label: {en: Once or a few times, de: Ein- oder wenige Male}}
      - {code: regularly, label: {en: Regularly (for example a robot vacuum at home), de: Regelmäßig (zum Beispiel ein Saugroboter zu Hause)}}
      - {code: professionally, label: {en: I work or study with robots, de: Ich arbeite oder studiere mit Robotern}}
      - {code: not-said, label: {en: Prefer not to say, de: Keine Angabe}}
