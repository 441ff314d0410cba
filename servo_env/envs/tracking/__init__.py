"""servo_env/ServoTracking-v0: the servo in its velocity loop, tuned to track a reference.

``config.py`` holds the options (``TrackingConfig``), ``reward.py`` the reward a rig
can log (``TrackingReward``), ``interface.py`` what a tuner knows
(``TrackingInterface``), ``core.py`` the batched core (``TrackingCore``: the shared
``envs.core.EnvCore`` with the loop closed and that reward, a sibling of ServoTuning's
``TuningCore``), ``envs.py`` the Gymnasium single env and both vector envs.
"""
