# Installs the Python package src/vs_grasping through catkin (do not run directly).
from setuptools import setup
from catkin_pkg.python_setup import generate_distutils_setup

setup(**generate_distutils_setup(packages=[
    "vs_grasping", "vs_grasping.robot", "vs_grasping.sim", "vs_grasping.perception", "vs_grasping.mapping",
    "vs_grasping.planning", "vs_grasping.executive", "vs_grasping.bench", "vs_grasping.nodes",
    "vs_grasping.training",
], package_dir={"": "src"}))
