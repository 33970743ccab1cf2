from glob import glob

from setuptools import find_packages, setup

PACKAGE = "wmr_slip_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"share/{PACKAGE}/config/scenarios", glob("config/scenarios/*.yaml")),
        (f"share/{PACKAGE}/config/robots", glob("config/robots/*.yaml")),
        (f"share/{PACKAGE}/config/sweeps", glob("config/sweeps/*.yaml")),
        (f"share/{PACKAGE}/config/paths", glob("config/paths/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wmr_slip_control maintainers",
    maintainer_email="wmr-slip-control@example.com",
    description="Slip-aware sliding-mode trajectory tracking for four-wheel skid-steer robots.",
    license="Apache-2.0",
    extras_require={
        "test": ["pytest"],
        # wmr_sweep and wmr_tune; make demo and the nodes do not need them.
        "sweep": ["optuna==5.1.0", "cmaes==0.13.1", "ray==2.61.0", "pyarrow==26.0.1", "tqdm==4.70.1"],
    },
    entry_points={
        "console_scripts": [
            "reference_generator = wmr_slip_control.nodes.launcher:reference_generator",
            "slip_observer = wmr_slip_control.nodes.launcher:slip_observer",
            "tracker = wmr_slip_control.nodes.launcher:tracker",
            "skid_steer_sim = wmr_slip_control.nodes.launcher:skid_steer_sim",
            "bag_recorder = wmr_slip_control.nodes.launcher:bag_recorder",
            "wmr_bringup = wmr_slip_control.tools.bringup:main",
            "wmr_paper = wmr_slip_control.tools.paper:main",
            "wmr_evaluate = wmr_slip_control.tools.evaluate:main",
            "wmr_replay = wmr_slip_control.tools.replay:main",
            "wmr_sweep = wmr_slip_control.tools.sweep:main",
            "wmr_tune = wmr_slip_control.tools.tune:main",
            "wmr_physics = wmr_slip_control.tools.physics_experiments:main",
        ],
    },
)
