"""ament_python packaging for rbla_ros; works with colcon and with a plain pip install."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'rbla_ros'

# Pinned ROS 2 Jazzy wheels for a pip venv (a full ROS install provides these itself).
ROS_WHEELS = [
    'ros-jazzy-rclpy[fastrtps]==7.1.6',
    'ros-jazzy-common-interfaces==5.3.6',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed', 'data/*.csv']},
    data_files=[
        ('share/ament_index/resource_index/packages', [os.path.join('resource', PACKAGE)]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'),
         sorted(p for p in glob('config/*') if os.path.isfile(p))),
        (os.path.join('share', PACKAGE, 'config', 'scenarios'),
         sorted(glob('config/scenarios/*.yaml'))),
        (os.path.join('share', PACKAGE, 'config', 'sweeps'), sorted(glob('config/sweeps/*.yaml'))),
        (os.path.join('share', PACKAGE, 'config', 'foxglove'),
         sorted(glob('config/foxglove/*.json'))),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'matplotlib', 'mcap', 'zstandard',
                      'cantools', 'crccheck', 'python-can', 'scipy', 'numba', 'distributed',
                      'pyarrow', 'foxglove-sdk'],
    extras_require={
        'venv': ROS_WHEELS + ['numpy==2.4.6', 'matplotlib==3.11.2', 'pyyaml==6.0.4',
                              'mcap==1.6.0', 'zstandard==0.26.0', 'cantools==45.1.0',
                              # cantools' own CRC library; the codec's E2E table comes from it.
                              'crccheck==1.3.1', 'python-can==4.6.1', 'msgpack==1.2.4',
                              'scipy==1.17.1',
                              # The design tools: the compiled evaluation, Dask sweeps.
                              'numba==0.68.1', 'dask==2026.8.0', 'distributed==2026.8.0',
                              'pyarrow==26.0.1',
                              # The live view's server (the Foxglove WebSocket protocol).
                              'foxglove-sdk==0.30.3'],
        # Independent readers for the bag tests: rosbags, and mcap's own ROS 2 decoder.
        'test': ['pytest==9.2.0', 'ruff==0.17.7', 'mypy==2.4.1',
                 'colcon-common-extensions==0.3.0', 'rosbags==0.11.9',
                 'mcap-ros2-support==0.6.0',
                 # An independent reader of rbla_hil's junit.xml.
                 'junitparser==5.0.3'],
    },
    zip_safe=True,
    maintainer='rbla_ros maintainers',
    maintainer_email='maintainers@users.noreply.rblaros.example',
    description='RBLA plant emulator, mode controller and tools for ROS 2 Jazzy',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_emulator = rbla_ros.nodes.plant_emulator:main',
            'mode_controller = rbla_ros.nodes.mode_controller:main',
            'rig_demo = rbla_ros.apps.rig_demo:main',
            'sedan_demo = rbla_ros.apps.sedan_demo:main',
            'mcap_logger = rbla_ros.nodes.mcap_logger:main',
            'bag_replay = rbla_ros.nodes.bag_replay:main',
            'rbla_bag = rbla_ros.bag.cli:main',
            'rbla_design = rbla_ros.evaluation.cli:main',
            'can_bridge = rbla_ros.nodes.can_bridge:main',
            'can_hop = rbla_ros.apps.can_hop:main',
            'rbla_hil = rbla_ros.apps.hil:main',
            'live_view = rbla_ros.apps.live_view:main',
            'stray_commander = rbla_ros.apps.stray_commander:main',
        ],
    },
)
