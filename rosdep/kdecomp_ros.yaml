# rosdep keys that kdecomp_ros's package.xml needs and ros/rosdistro's rosdep database
# lacks (none of the four is in the copy of its rosdep/python.yaml read on 2026-12-13).
# Add this file as a rosdep source (docs/REAL_ROBOT.md), then `rosdep install` resolves
# every key. The pip ones install the newest release; requirements.txt pins the versions
# tested.
python3-threadpoolctl:
  debian: [python3-threadpoolctl]
  fedora: [python3-threadpoolctl]
  ubuntu: [python3-threadpoolctl]
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  fedora:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-gmr-pip:
  debian:
    pip:
      packages: [gmr]
  fedora:
    pip:
      packages: [gmr]
  ubuntu:
    pip:
      packages: [gmr]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  fedora:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
