from setuptools import find_packages, setup

package_name = 'vbs_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['profiles/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='VBS developers',
    maintainer_email='vbs@example.org',
    description='Heave, ballast tank, pump and valve physics of the VBS (paper eq. 1-20), the design report, and the plant node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = vbs_sim.nodes.plant_node:main',
            'report = vbs_sim.report:main',
        ],
    },
)
