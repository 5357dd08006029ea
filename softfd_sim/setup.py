from glob import glob

from setuptools import find_packages, setup

package_name = 'softfd_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.npz']},     # the demo's reduced plant (softfd_sim.PROTOTYPE_REDUCED_MODEL)
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='softfd developers',
    maintainer_email='dev@example.com',
    description='FEM simulator of the three-segment pneumatic soft trunk',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fem_sim = softfd_sim.fem_sim_node:main',
            'link_relay = softfd_sim.link_relay_node:main',
            'sim_bench = softfd_sim.sim_bench:main',
            'sim_snapshots = softfd_sim.sim_snapshots:main',
        ],
    },
)
