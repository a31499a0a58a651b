"""ament_python package upspru_dynamics (core, msg_adapters, nodes, analysis tools)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'upspru_dynamics'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, PACKAGE + '.*', 'msg_adapters', 'msg_adapters.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.rviz')),
        ('share/' + PACKAGE + '/config/ros2_control', glob('config/ros2_control/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools', 'numpy', 'PyYAML', 'scipy', 'rosbags', 'matplotlib'],
    # design (doc/design.md): no rosdep key for these; requirements.txt pins them
    extras_require={'design': ['pymoo', 'dask', 'distributed']},
    zip_safe=True,
    maintainer='upspru_dynamics maintainers',
    maintainer_email='maintainers@upspru.dev',
    description='Feedforward inverse dynamics of the 3UPS-PRU parallel robot',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'upspru_dynamics = upspru_dynamics.analysis.cli:main',
            'dynamics_node = upspru_dynamics.nodes.dynamics_node:main',
            'demo_setpoints = upspru_dynamics.nodes.demo_setpoints:main',
            'plant_node = upspru_dynamics.nodes.plant_node:main',
        ],
    },
)
