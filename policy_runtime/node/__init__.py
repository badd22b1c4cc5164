"""The policy runtime node: the one process that writes ``cmd_vel`` for a robot.

Threads and who owns what:

- :mod:`.sensors` -- one worker thread per subscribed robot topic reads a zenoh
  ``RingChannel(1)`` (newest sample only), decodes the CDR sample and stores the latest frame;
  malformed samples are counted and dropped. :mod:`.obstacles` -- the cloud's points that can
  block the robot, pure geometry that training shares without zenoh.
- :mod:`.encoders` and :mod:`.encoder_process` -- two threads hand each new LiDAR and camera
  frame to a child process that encodes it for the active learned planner (its own GIL, lower
  priority), so slow encoding never touches a tick; :mod:`.encoder_errors` -- what both sides
  raise.
- :mod:`.loop` -- the control loop thread: the only owner of the active planner, the trial and
  the e-stop latch, and the only publisher of ``cmd_vel``, the plan, ``status`` and ``events``.
  It ticks on monotonic deadlines; control-plane requests are handed to it through a mailbox and
  applied between two ticks, which is what makes planner switches atomic.
- :mod:`.control_plane` -- queryable threads that parse requests, hand them to the loop, wait for
  its answer and reply.
- :mod:`.safety` -- the rules every planner's command passes through.
- :mod:`.planners` -- learned (fusion policy), classical (dynamic window), external (relay of
  move_base), idle; :mod:`.clearance` -- the per-frame distance field the classical one reads.
- :mod:`.config` -- the YAML configuration (``runtime.example.yaml`` shows every field).
- :mod:`.node` -- wiring and shutdown; :mod:`.command` -- ``navstudy runtime``.

Decisions: switching planner is refused while a trial runs (``trial running``), so a trial's
telemetry names one planner; the learned and classical planners drive only during a trial (they
plan to its goal), the external one whenever it is active (move_base has its own goal); a
faulted planner stays refused until the runtime restarts.
"""
