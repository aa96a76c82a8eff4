from setuptools import find_packages, setup

package_name = 'pneumatic_eval'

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
    description='Evaluator for the pneumatic axis: MCAP recording, the index I(e,u), offline analysis and the paper comparison.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'evaluator_node = pneumatic_eval.evaluator_node:main',
            'analyze = pneumatic_eval.analyze:main',
            'compare = pneumatic_eval.compare:main',
            'bench = pneumatic_eval.bench.cli:main',
            'repair_bag = pneumatic_eval.bag_repair:main',
            'study = pneumatic_eval.study.cli:main',
            'tune = pneumatic_eval.study.tune:main',
            'identify = pneumatic_eval.identification.cli:main',
        ],
    },
)
