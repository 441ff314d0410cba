"""Tuners of servo_env/ServoTuning-v1: baselines, learned policies, their benchmark and runs."""
