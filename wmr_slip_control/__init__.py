"""Slip-aware trajectory tracking for four-wheel skid-steer robots (ROS 2)."""

__version__ = "0.1.0"
