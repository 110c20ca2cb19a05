from glob import glob

from setuptools import find_packages, setup

package_name = 'physguide_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['sample_data/*.json', 'sample_data/*/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
    ],
    install_requires=['setuptools', 'pyyaml', 'numpy', 'rosbags', 'tqdm'],
    zip_safe=True,
    maintainer='physguide maintainers',
    maintainer_email='maintainers@physguide.dev',
    description='Launch files, graph runner, bag tools and the physguide command line.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'physguide = physguide_bringup.cli:main',
            'bag_player = physguide_bringup.nodes.bag_player:main',
            'bag_recorder = physguide_bringup.nodes.bag_recorder:main',
        ],
    },
)
