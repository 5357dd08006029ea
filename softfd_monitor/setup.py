from glob import glob

from setuptools import find_packages, setup

package_name = 'softfd_monitor'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='softfd developers',
    maintainer_email='dev@example.com',
    description='Fault detection for the soft trunk',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'calibrate_thresholds = softfd_monitor.calibrate:main',
            'demo = softfd_monitor.demo:main',
            'fault_recordings = softfd_monitor.fault_recordings:main',
            'fd_monitor = softfd_monitor.fd_monitor_node:main',
            'mocap_state = softfd_monitor.mocap_state_node:main',
            'scenario = softfd_monitor.ros_scenario:main',
        ],
    },
)
