"""The sample subscriptions match reliable and best-effort publishers alike."""

from kdecomp_ros.ros import qos
import pytest
from rclpy.qos import (qos_check_compatible, qos_profile_sensor_data, QoSCompatibility,
                       ReliabilityPolicy)


@pytest.mark.parametrize('publisher', [qos.SAMPLES, qos_profile_sensor_data],
                         ids=['reliable', 'best_effort'])
def test_sample_subscription_matches_any_sample_publisher(publisher):
    compatibility, reason = qos_check_compatible(publisher, qos.SAMPLE_SUBSCRIPTION)
    # WARNING only says liveliness is left to the middleware's default on both sides.
    assert compatibility != QoSCompatibility.ERROR, reason


def test_a_reliable_subscription_would_miss_a_best_effort_tracker():
    # Why SAMPLE_SUBSCRIPTION is best effort: the check above is not vacuous.
    compatibility, _ = qos_check_compatible(qos_profile_sensor_data, qos.SAMPLES)
    assert compatibility == QoSCompatibility.ERROR


def test_sample_subscription_holds_a_second_at_1khz():
    assert qos.SAMPLE_SUBSCRIPTION.depth >= 1000
    assert qos.SAMPLE_SUBSCRIPTION.reliability == ReliabilityPolicy.BEST_EFFORT
