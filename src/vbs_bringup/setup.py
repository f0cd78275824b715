from setuptools import find_packages, setup

package_name = 'vbs_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['config/*.yaml', 'config/*.xml', 'missions/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='VBS developers',
    maintainer_email='vbs@example.org',
    description='Launcher, parameter profiles, missions, MCAP recorder, replay and analysis of the VBS graph; the in-process closed loop (sim + driver + control).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'launch = vbs_bringup.launcher:main',
            'recorder = vbs_bringup.nodes.recorder_node:main',
            'mission = vbs_bringup.nodes.mission_node:main',
            'replay = vbs_bringup.nodes.replay_node:main',
            'foxglove = vbs_bringup.nodes.foxglove_node:main',
        ],
    },
)
