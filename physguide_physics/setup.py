from setuptools import find_packages, setup

package_name = 'physguide_physics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['robot/config/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'mujoco==4.0.1', 'mink==1.3.0', 'pyyaml', 'tqdm'],
    zip_safe=True,
    maintainer='physguide maintainers',
    maintainer_email='maintainers@physguide.dev',
    description='Humanoid model, MuJoCo tracking, contacts, mocap import and retargeting.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'physics_tracker = physguide_physics.nodes.tracker_node:main',
            'robot_retargeter = physguide_physics.nodes.robot_retargeter_node:main',
        ],
    },
)
