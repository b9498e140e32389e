"""Message <-> array conversions (quadfail_ros/convert.py): what a node puts on the wire."""

from __future__ import annotations

import numpy as np

from quadfail_core.wire import observation_from_state
from quadfail_ros import convert


def test_a_stopped_rotor_reads_zero_not_a_subnormal():
    msg = convert.rotor_state_msg(np.array([3.0e-323, 1e-12, 1e-9, 512.25]), np.array([0.0, 1.0, 1.0, 0.5]), 1.5)
    assert msg.velocity.tolist() == [0.0, 0.0, 1e-9, 512.25]
    assert msg.effort.tolist() == [0.0, 1.0, 1.0, 0.5]
    assert list(msg.name) == ["rotor_1", "rotor_2", "rotor_3", "rotor_4"]
    assert convert.msg_time(msg.header.stamp) == 1.5


def test_odometry_round_trip_is_the_observation_eval_uses():
    state = np.array([1.0, -2.0, 0.5, 0.1, -0.2, 19.0, 0.3, -0.2, 2.5, 4.0, -5.0, -100.0])
    decoded = convert.state_from_odometry(convert.odometry_from_state(state, 0.0))
    assert np.array_equal(decoded, observation_from_state(state)[0])
