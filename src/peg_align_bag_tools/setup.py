from setuptools import find_packages, setup

PACKAGE = 'peg_align_bag_tools'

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
    description='Record and replay rosbag2 bags with rosbags',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'bag_record = peg_align_bag_tools.bag_record:main',
            'bag_play = peg_align_bag_tools.bag_play:main',
            'bag_reindex = peg_align_bag_tools.bag_reindex:main',
        ],
    },
)
