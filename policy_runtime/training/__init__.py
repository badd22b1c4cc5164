"""Learning the policies from demonstrations: datasets from ROS bags, behaviour cloning, evaluation.

The pipeline is ``navstudy dataset build`` (ROS 1 or ROS 2 bags in SCAND's layout to compact
per-bag shards), ``navstudy sim-record`` (simulator demonstrations written as SCAND-style ROS 1
bags, so one pipeline serves real and simulated data), ``navstudy train`` and ``navstudy
evaluate``. Each command module keeps torch imports inside ``run`` so that ``--help`` stays fast.
"""
