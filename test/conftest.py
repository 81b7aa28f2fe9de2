"""Test-wide settings: DDS discovery stays on this machine."""

import os

# ROS 2 Jazzy discovers over the whole subnet by default; tests only talk on loopback.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
