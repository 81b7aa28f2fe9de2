"""package.xml, rosdep/kdecomp_ros.yaml and requirements.txt name the same dependencies."""

from pathlib import Path
import re
import xml.etree.ElementTree as ET

import yaml

REPO = Path(__file__).resolve().parents[1]
# Keys of package.xml that rosdep's own database lacks (checked against ros/rosdistro's
# rosdep/python.yaml): the package's rosdep source must define each.
NOT_IN_ROSDEP = {'python3-threadpoolctl', 'python3-rosbags-pip', 'python3-gmr-pip',
                 'python3-mcap-pip'}


def package_keys() -> set:
    """Return every dependency key of package.xml."""
    root = ET.parse(REPO / 'package.xml').getroot()
    return {e.text.strip() for e in root if e.tag.endswith('depend')}


def test_the_rosdep_source_defines_the_keys_rosdep_lacks_and_nothing_else():
    keys = package_keys()
    source = yaml.safe_load((REPO / 'rosdep' / 'kdecomp_ros.yaml').read_text())
    assert {k for k in keys if k.endswith('-pip')} <= NOT_IN_ROSDEP <= keys
    assert set(source) == NOT_IN_ROSDEP
    for key, platforms in source.items():
        assert set(platforms) == {'debian', 'fedora', 'ubuntu'}, key


def test_each_pip_package_of_the_source_is_pinned_in_requirements():
    pinned = {re.split(r'[=<>\[]', line)[0].strip().lower()
              for line in (REPO / 'requirements.txt').read_text().splitlines()
              if line.strip() and not line.startswith('#')}
    source = yaml.safe_load((REPO / 'rosdep' / 'kdecomp_ros.yaml').read_text())
    for key, platforms in source.items():
        for rule in platforms.values():
            names = rule['pip']['packages'] if isinstance(rule, dict) else [
                re.sub(r'^python3-', '', name) for name in rule]
            assert set(names) <= pinned, (key, names)
