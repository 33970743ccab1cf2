"""Shared test set-up.

Any test process may create an rclpy context, so DDS is confined to loopback and to a domain id
of this test session's own before anything imports rclpy.
"""

import os

from wmr_slip_control.tools.launch import ros_environment, session_domain_id

os.environ.update(ros_environment(session_domain_id()))


import pytest  # noqa: E402 - after the environment is set


@pytest.fixture
def harness():
    """Nodes and a probe in one executor, in a private rclpy context (test/ros_harness.py)."""
    from ros_harness import harness_in_new_context

    with harness_in_new_context() as h:
        yield h
