"""The robot side of navstudy: the policy runtime node, its planners and models, the simulator.

Nothing of navstudy is imported here; ``policy_runtime.protocol`` and ``policy_runtime.rosmsg`` are
torch-free, so that the service can speak the control plane without loading the model.
"""
