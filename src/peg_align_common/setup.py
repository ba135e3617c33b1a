from setuptools import find_packages, setup

PACKAGE = 'peg_align_common'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='peg_align developers',
    maintainer_email='dev@peg-align.invalid',
    description='The robot and camera contract, and node plumbing, shared by the peg-alignment nodes',
    license='Apache-2.0',
    tests_require=['pytest'],
)
