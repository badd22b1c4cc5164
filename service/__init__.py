"""The study management service: settings, database, scheduling, robot link, JSON API, pages, CLI.

``import service`` never imports torch: the robot side is reached over zenoh only.
"""
