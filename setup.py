"""Package layout: ``cmt_core/`` installs as ``cmt_core``; ``plugins/`` as ``cmt_plugins``.

Everything else lives in pyproject.toml; this file only computes the package list, which
setuptools cannot express declaratively for a renamed folder.
"""

from setuptools import find_packages, setup

packages = find_packages(include=["cmt_core", "cmt_core.*"])
packages += ["cmt_plugins" + p[len("plugins"):] for p in find_packages(include=["plugins", "plugins.*"])]

setup(packages=packages, package_dir={"cmt_plugins": "plugins"})
