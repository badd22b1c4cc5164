"""The JSON API, mounted under ``/api``."""
