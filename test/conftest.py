"""Shared test set-up.

Any test process may create an rclpy context, so DDS is confined to loopback and to a domain id
of this test session's own before anything imports rclpy.
"""

import os

from wmr_slip_control.tools.launch import ros_environment, session_domain_id

os.environ.update(ros_environment(session_domain_id()))
