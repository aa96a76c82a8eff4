import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'pneumatic_common'
# The workspace's one parameter set, config/ beside src/. colcon runs this file in the source
# directory and, with --symlink-install, in the build directory through a symlink to it; it
# wants data files relative to where it runs: config/ found from the file's real location,
# then named relative to the working directory.
config_dir = os.path.relpath(os.path.join(os.path.dirname(os.path.realpath(__file__)),
                                          '..', '..', 'config'))

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', sorted(glob(os.path.join(config_dir, '*.yaml')))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneumatic_axis maintainers',
    maintainer_email='maintainers@pneumatic-axis.invalid',
    description='What every pneumatic_axis package shares: the topic contract, the CDR codec, '
                'parameter reading and the config files, the node runtime, diagnostics, timing '
                'statistics, the reference buffer and the velocity filter.',
    license='Apache-2.0',
)
