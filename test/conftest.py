"""Shared test set-up.

Any test process may create an rclpy context, so DDS is confined to loopback and to a domain id
of this test session's own before anything imports rclpy.
"""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
