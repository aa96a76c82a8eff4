from setuptools import find_packages, setup

package_name = 'pneumatic_controllers'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='pneumatic_axis maintainers',
    maintainer_email='maintainers@pneumatic-axis.invalid',
    description='PID, exact linearization and sliding mode controllers for the pneumatic axis, with the reference generator.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'reference_node = pneumatic_controllers.reference_node:main',
            'pid_node = pneumatic_controllers.pid_node:main',
            'fl_node = pneumatic_controllers.fl_node:main',
            'smc_node = pneumatic_controllers.smc_node:main',
            'controller_node = pneumatic_controllers.controller_node:main',
        ],
        # The control laws by name (pneumatic_controllers.laws); another distribution
        # adds its own law with one line in this group.
        'pneumatic_controllers.laws': [
            'pid = pneumatic_controllers.pid:from_parameters',
            'fl = pneumatic_controllers.feedback_linearization:from_parameters',
            'smc = pneumatic_controllers.sliding_mode:from_parameters',
        ],
    },
)
