from glob import glob

from setuptools import find_packages, setup

package_name = 'softfd_arduino_bridge'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/firmware', ['firmware/build.sh']),
        ('share/' + package_name + '/firmware/softfd_bridge', glob('firmware/softfd_bridge/*')),
        ('share/' + package_name + '/firmware/sim', glob('firmware/sim/*.c')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='softfd developers',
    maintainer_email='dev@example.com',
    description='Serial bridge between actuator_cmd and the Arduino that drives the pumps and valves',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'arduino_bridge = softfd_arduino_bridge.arduino_bridge_node:main',
        ],
    },
)
