"""Maps the top-level services/, devices/ and configs/ folders into the lbg_net namespace.

Nothing named bare ``services`` or ``devices`` is ever installed.
"""

from setuptools import find_packages, setup

MAPPED = ("services", "devices", "configs")

packages = find_packages(include=["lbg_net", "lbg_net.*"])
package_dir = {"lbg_net": "lbg_net"}
for top in MAPPED:
    package_dir[f"lbg_net.{top}"] = top
    packages.append(f"lbg_net.{top}")
    packages += [f"lbg_net.{top}.{sub}" for sub in find_packages(top)]

setup(
    packages=packages,
    package_dir=package_dir,
    package_data={"lbg_net.configs": ["*.yaml", "*.dbc", "**/*.yaml", "**/*.dbc", "**/*.json5"],
                  "lbg_net.record": ["msg/*.msg"]},  # the lbg_msgs ROS 2 definitions
)
