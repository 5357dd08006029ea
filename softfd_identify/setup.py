from glob import glob

from setuptools import find_packages, setup

package_name = 'softfd_identify'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='softfd developers',
    maintainer_email='dev@example.com',
    description='POD model reduction and adaptive RBF neural-network identification (deterministic learning) of the soft trunk, trained offline from rosbag2 bags',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'evaluate = softfd_identify.evaluate:main',
            'excitation = softfd_identify.excitation_node:main',
            'id_bench = softfd_identify.id_bench:main',
            'identifier = softfd_identify.identifier_node:main',
            'pod_basis = softfd_identify.pod_basis:main',
            'record = softfd_identify.record_node:main',
            'replay = softfd_identify.replay_node:main',
            'train = softfd_identify.train:main',
            'train_bank = softfd_identify.train_bank:main',
        ],
    },
)
