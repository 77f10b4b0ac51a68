from setuptools import find_packages, setup

EXTRAS = {
    "train": ["torch>=2.2,<2.15", "stable-baselines3>=2.3", "onnx>=1.15", "onnxruntime>=1.17"],
    "sim2real": ["opencv-python-headless>=4.8", "pupil-apriltags>=1.0.4", "motioncapture>=1.0a1"],
    "ray": ["ray>=2.9"],
    "dev": ["pytest>=7.4", "hypothesis>=6.90", "pupil-apriltags>=1.0.4", "opencv-python-headless>=4.8"],
}
EXTRAS["all"] = sorted({req for reqs in EXTRAS.values() for req in reqs})

setup(
    name="pb_pursuit",
    version="0.1.0",
    description="PyBullet Tello gym for multi-pursuit evasion (AMS-DRL) with a Sim2Real pipeline",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    python_requires=">=3.10",
    packages=find_packages(include=["pb_pursuit", "pb_pursuit.*"]) + ["pb_pursuit.urdf"],
    package_dir={"pb_pursuit.urdf": "urdf"},
    package_data={"pb_pursuit.urdf": ["*.urdf", "*.obj", "*.mtl", "*.png"]},
    install_requires=[
        "numpy>=1.24",
        "numba>=0.58",
        "pybullet>=3.2.5",
        "gymnasium>=0.29",
        "pettingzoo>=1.24",
        "pyyaml>=6.0",
        "rich>=13.0",
        "matplotlib>=3.7",
    ],
    extras_require=EXTRAS,
    entry_points={"console_scripts": ["pb-pursuit=pb_pursuit.cli:main"]},
)
