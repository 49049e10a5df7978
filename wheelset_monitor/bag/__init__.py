"""Offline bag tools (rosbags): synth, replay, play."""
