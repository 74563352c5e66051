"""The package list, which pyproject.toml alone cannot say: the repo keeps its configs in a
top-level `conf/` (the layout of DESIGN.md), and a wheel must carry them. setuptools maps that
directory onto `gazebench/conf/` inside the wheel; `gazebench.runtime.paths.CONF_DIR` finds
it there in an installed package and at `conf/` in a checkout or an editable install.
Everything else about the package is in pyproject.toml."""

from setuptools import find_namespace_packages, find_packages, setup

setup(
    packages=find_packages(include=["gazebench", "gazebench.*"])
    + ["gazebench.conf"]
    + [f"gazebench.conf.{p}" for p in find_namespace_packages(where="conf")],
    package_dir={"gazebench.conf": "conf"},
    package_data={"gazebench.conf": ["*.yaml", "**/*.yaml"]},
    include_package_data=False,
)
