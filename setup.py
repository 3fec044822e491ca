"""Maps the folder ``nodes/`` onto the package ``hairgraph_nodes`` (pyproject.toml's
static package list cannot rename a folder and find its subpackages at once)."""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["hairgraph", "hairgraph.*"])
    + ["hairgraph_nodes"]
    + [f"hairgraph_nodes.{p}" for p in find_packages("nodes")],
    package_dir={"hairgraph_nodes": "nodes"},
)
