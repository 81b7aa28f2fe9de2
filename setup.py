"""Setup script of the kdecomp_ros ament_python package."""

from glob import glob

from setuptools import find_packages
from setuptools import setup

package_name = 'kdecomp_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config/robots',
         glob('config/robots/*.yaml') + glob('config/robots/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='kdecomp_ros maintainers',
    maintainer_email='maintainer@example.com',
    description='Model-free kinematic recalibration by kinematics decomposition.',
    license='Apache-2.0',
    # colcon picks its pytest test step from these; setuptools >= 72 ignores tests_require.
    tests_require=['pytest'],
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'sim_arm = kdecomp_ros.nodes.sim_arm:main',
            'learner = kdecomp_ros.nodes.learner:main',
            'evaluator = kdecomp_ros.nodes.evaluator:main',
            'recorder = kdecomp_ros.nodes.recorder:main',
            'kdecomp = kdecomp_ros.cli.main:main',
        ],
    },
)
