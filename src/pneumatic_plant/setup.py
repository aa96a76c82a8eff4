from setuptools import find_packages, setup

package_name = 'pneumatic_plant'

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
    description='Servo-pneumatic cylinder axis: the model of Weist and Arteaga, eqs. (2)-(7), the simulated plant node and the hardware driver.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_node = pneumatic_plant.plant_node:main',
            'driver_node = pneumatic_plant.driver_node:main',
            'device_emulator = pneumatic_plant.device_emulator:main',
            'estop = pneumatic_plant.commands.estop:main_estop',
            'reset_estop = pneumatic_plant.commands.estop:main_reset_estop',
            'lifecycle = pneumatic_plant.commands.lifecycle:main',
            'param_get = pneumatic_plant.commands.param:main_get',
            'param_set = pneumatic_plant.commands.param:main_set',
        ],
    },
)
