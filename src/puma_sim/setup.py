import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'puma_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'urdf'), glob('urdf/*')),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='peg_align developers',
    maintainer_email='dev@peg-align.invalid',
    description='Simulated Puma 560 with an uncalibrated wrist camera',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'puma_sim_node = puma_sim.puma_sim_node:main',
        ],
    },
)
