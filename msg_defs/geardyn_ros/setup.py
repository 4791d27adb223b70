"""colcon / ament_python build of the geardyn_ros Python package (the source is at the
repository root, ../../geardyn_ros). Metadata (version, entry points) comes from the root
pyproject.toml, so there is one place to change it; pip users install from the root instead."""

import re
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PYPROJECT = (ROOT / "pyproject.toml").read_text()
VERSION = re.search(r'^version = "([^"]+)"', PYPROJECT, re.M).group(1)
SCRIPTS = re.findall(r'^(\w+) = "([\w.:]+)"', PYPROJECT.split("[project.scripts]", 1)[1].split("\n[", 1)[0], re.M)

# the ament index marker: an empty file named after the package
marker = HERE / "build" / "ament_index" / "geardyn_ros"
marker.parent.mkdir(parents=True, exist_ok=True)
marker.touch()
rel_root = Path("..") / ".."

setup(
    name="geardyn_ros",
    version=VERSION,
    packages=find_packages(where=str(rel_root), include=["geardyn_ros", "geardyn_ros.*"]),
    package_dir={"": str(rel_root)},
    package_data={"geardyn_ros.core": ["examples/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [str(marker.relative_to(HERE))]),
        ("share/geardyn_ros", ["package.xml"]),
    ],
    zip_safe=False,
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in SCRIPTS]},
)
