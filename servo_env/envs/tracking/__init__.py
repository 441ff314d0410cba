"""servo_env/ServoTracking-v0: the servo in its velocity loop, tuned to track a reference.

``config.py`` holds the options (``TrackingConfig``), ``reward.py`` the reward a rig
can log (``TrackingReward``), ``core.py`` the batched core (``TrackingCore``, the
ServoTuning core with the loop closed and that reward), ``envs.py`` the Gymnasium
single env and both vector envs.
"""
