from setuptools import find_packages, setup

package_name = 'vbs_drivers'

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
    description='Driver of the VBS: limits and interlocks, sensor conversion, sim and serial (Arduino Uno) backends, the host side of the Uno link, and the hardware-in-the-loop Uno stage (the vbs_uno firmware in simavr).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'driver = vbs_drivers.nodes.driver_node:main',
            'hil_plant = vbs_drivers.nodes.hil_plant_node:main',
        ],
    },
)
