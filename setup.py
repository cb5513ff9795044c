"""Package layout: ``factors/`` installs as ``theograph.factors``, ``viz/`` as ``theograph.viz`` and ``bench/`` as
``theograph.bench``."""

from setuptools import find_packages, setup

MAPPED = {"theograph.factors": "factors", "theograph.viz": "viz", "theograph.bench": "bench"}

packages = find_packages(include=["theograph", "theograph.*"])
package_dir = {"theograph": "theograph"}
for name, folder in MAPPED.items():
    packages.append(name)
    package_dir[name] = folder
    packages += [f"{name}.{sub}" for sub in find_packages(folder)]

setup(packages=packages, package_dir=package_dir)
