"""ament_python package ``task_recognition``: reverse-control task recognition."""
import os
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'task_recognition'

# Parameter files live in the repository's top-level config/ directory (../../config from here), shared by
# all packages. colcon wants data_files relative to the working directory of setup.py.
config_dir = Path(__file__).resolve().parent.parent.parent / 'config'
config_files = sorted(os.path.relpath(path) for path in config_dir.glob('*.yaml'))

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{package_name}']),
        (f'share/{package_name}', ['package.xml']),
        (f'share/{package_name}/config', config_files),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Task Recognition Team',
    maintainer_email='dev@example.com',
    description='Recognition of the tasks a humanoid is executing by reverse control (Hak et al. 2012).',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'task-recognition = task_recognition.cli:main',
            'recognizer = task_recognition.nodes.recognizer:main',
            'mocap_ik = task_recognition.nodes.mocap_ik:main',
            'replay = task_recognition.nodes.replay:main',
            'analyze = task_recognition.cli:analyze_main',
        ],
    },
)
