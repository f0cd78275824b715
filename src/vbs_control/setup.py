from setuptools import find_packages, setup

package_name = 'vbs_control'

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
    description='Depth estimation and control of the VBS, the time-optimal bound and run metrics; the depth controller node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'depth_controller = vbs_control.nodes.depth_controller_node:main',
        ],
    },
)
