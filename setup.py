from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'ergorow_ros'


def tree_data_files(root):
    """Map every directory below ``root`` to its files, keeping the layout in share/."""
    entries = []
    for folder, _, files in os.walk(root):
        paths = [os.path.join(folder, f) for f in sorted(files)]
        if paths:
            entries.append((os.path.join('share', package_name, folder), paths))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'tools']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'),
         sorted(glob('config/*.yaml') + glob('config/*.json') + glob('config/*.xml'))),
    ] + tree_data_files('bags'),
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ergorow_ros developers',
    maintainer_email='dev@ergorow.invalid',
    description='Online inverse dynamics of a rower on an instrumented ergometer.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ergorow = ergorow_ros.cli:main',
            'ergorow_node = ergorow_ros.cli:node_main',
        ],
    },
)
