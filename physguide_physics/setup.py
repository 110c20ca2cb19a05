from setuptools import find_packages, setup

package_name = 'physguide_physics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'mujoco==4.0.1', 'tqdm'],
    zip_safe=True,
    maintainer='physguide maintainers',
    maintainer_email='maintainers@physguide.dev',
    description='Humanoid model, MuJoCo tracking, contacts, mocap import and retargeting.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'physics_tracker = physguide_physics.nodes.tracker_node:main',
        ],
    },
)
