from setuptools import find_packages, setup

PACKAGE = 'peg_align_control'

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
    description='Uncalibrated alignment: the method, its action server and client',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'align_server = peg_align_control.align_server:main',
            'align_client = peg_align_control.align_client:main',
        ],
    },
)
