"""Build script for dr_stereo_ros (ament_python; also a plain pip package)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'dr_stereo_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['weights/*.pt', 'weights/*.json', 'transport/*.xml']},
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        # The Fast DDS profile for camera drivers (docs/transport.md); one copy in the source.
        ('share/' + package_name + '/config',
         [package_name + '/transport/fastdds_large_messages.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    # Dependencies are pinned in requirements.txt (pip) and declared in package.xml
    # (rosdep); colcon builds must not pull wheels, so nothing is listed here.
    install_requires=['setuptools'],
    # Optional parts for a pip install (requirements.txt, which the tests use, pins all):
    # many bags on Ray, and the ONNX / OpenVINO export and runtimes.
    extras_require={
        'batch': ['ray==2.60.0'],
        'deploy': ['onnx==1.23.2', 'onnxruntime==1.31.1', 'openvino==2026.4.1',
                   'nncf==3.4.0'],
    },
    zip_safe=False,
    maintainer='dr_stereo_ros developers',
    maintainer_email='dr-stereo-ros@example.com',
    description='ROS 2 stereo depth node running DR-Stereo with per-pixel uncertainty.',
    license='MIT',
    python_requires='>=3.10',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'dr_stereo_node = dr_stereo_ros.commands.node:main',
            'dr-stereo-train = dr_stereo_ros.commands.train:main',
            'dr-stereo-eval = dr_stereo_ros.commands.evaluate:main',
            'dr-stereo-calibrate = dr_stereo_ros.commands.calibrate:main',
            'dr-stereo-replay = dr_stereo_ros.commands.replay:main',
            'dr-stereo-batch = dr_stereo_ros.commands.batch:main',
            'dr-stereo-bench = dr_stereo_ros.commands.bench:main',
            'dr-stereo-export = dr_stereo_ros.commands.export:main',
            'dr-stereo-adapt = dr_stereo_ros.commands.adapt:main',
        ],
    },
)
