"""Split files shipped with navstudy for ``navstudy reproduce`` (YAML, read by
:func:`policy_runtime.training.reproduce_split.load_split`); a package so that they install with
it and :func:`~policy_runtime.training.reproduce_split.shipped_split` finds them."""
