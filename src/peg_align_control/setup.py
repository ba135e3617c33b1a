import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'peg_align_control'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='peg_align developers',
    maintainer_email='dev@peg-align.invalid',
    description='Uncalibrated alignment action server, client, launcher and bag tools',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'align_server = peg_align_control.align_server:main',
            'align_client = peg_align_control.align_client:main',
            'launcher = peg_align_control.launcher:main',
            'bag_record = peg_align_control.bag_record:main',
            'bag_play = peg_align_control.bag_play:main',
        ],
    },
)
