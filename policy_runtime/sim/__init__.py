"""The simulated robot: a walkway, a Jackal-like unicycle, pedestrians and its sensors.

The library (``world``, ``robot``, ``people``, ``scenarios``, ``lidar``, ``camera``, ``metrics``,
``simulation``) imports neither zenoh nor torch, so that training can record demonstrations and
tests can step the world directly and deterministically. ``node`` puts it on the wire with the
same keys and CDR bytes as a Jackal behind zenoh-bridge-ros2dds; ``command`` is ``navstudy sim``.
"""
