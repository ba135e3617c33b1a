import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'peg_align_vision'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        (os.path.join('share', PACKAGE, 'config'), glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='peg_align developers',
    maintainer_email='dev@peg-align.invalid',
    description='Moving-window tracker and image-ellipse fitter',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tracker_node = peg_align_vision.tracker_node:main',
            'ellipse_fitter_node = peg_align_vision.ellipse_fitter_node:main',
        ],
    },
)
