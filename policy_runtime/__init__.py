"""The robot side of navstudy: the policy runtime node, its planners and models, the simulator.

Nothing of navstudy is imported here. ``policy_runtime.protocol`` and ``policy_runtime.rosmsg``
are torch-free, so that the service can speak the control plane without loading the model;
``policy_runtime.perception.pointcloud`` is torch-free and ``policy_runtime.node.obstacles``
torch- and zenoh-free, so that the runtime's sensor threads and training share them without
either cost; ``policy_runtime.wires`` (the robot wires) loads zenoh only in the wire that needs
it (rmw_zenoh's attachments), so that the runtime config, which names a wire, stays zenoh-free
for training, which imports it. ``tests/test_import_boundaries.py`` holds each of these to it.
"""
