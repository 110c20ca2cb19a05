from setuptools import find_packages, setup

package_name = 'physguide_perception'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['models/*.onnx', 'models/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'onnxruntime'],
    zip_safe=True,
    maintainer='physguide maintainers',
    maintainer_email='maintainers@physguide.dev',
    description='Keypoint formats and checks, detector and learned kinematic estimator.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'keypoint_detector = physguide_perception.nodes.keypoint_detector:main',
            'keypoints_check = physguide_perception.nodes.keypoints_check:main',
            'motion_estimator = physguide_perception.nodes.motion_estimator:main',
        ],
    },
)
