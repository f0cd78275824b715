from setuptools import find_packages, setup

package_name = 'vbs_uno'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='VBS developers',
    maintainer_email='vbs@example.org',
    description='The Arduino Uno unit of the VBS: its firmware, the contract of that firmware (board facts, line protocol, frames, codec, C header) and the simavr harness that runs it. Standard library only.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
