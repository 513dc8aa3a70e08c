"""Package layout: ``cmt_core/`` installs as ``cmt_core``; ``plugins/`` as ``cmt_plugins``.

Everything else lives in pyproject.toml; this file only computes the package list, which
setuptools cannot express declaratively for a renamed folder.
"""

from setuptools import find_namespace_packages, find_packages, setup

packages = find_packages(include=["cmt_core", "cmt_core.*"])
# shipped data folders (the model, the demo templates) hold no Python: namespace packages
packages += [p for p in find_namespace_packages(include=["cmt_core.assets", "cmt_core.assets.*"]) if p not in packages]
packages += ["cmt_plugins" + p[len("plugins"):] for p in find_packages(include=["plugins", "plugins.*"])]

setup(packages=packages, package_dir={"cmt_plugins": "plugins"})
