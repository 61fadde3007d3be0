"""Packaging beyond ``pyproject.toml``: ship the repository's ``configs/`` in the package.

``configs/`` (the named scenarios ``configs/scenarios/*.yaml`` and the agent settings
``configs/agents/*.yaml`` with the bases they extend, ``configs/agents/base/*.yaml``)
stays the one place these files are edited; the build maps it
to the package ``crowrow_env.configs``, so a wheel holds them as ``crowrow_env/configs/``
and an editable install reads them in place. :mod:`crowrow_env.scenario` finds them.
The shipped agents' checkpoints (``agents/checkpoints/``) are package data of ``agents``.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=["crowrow_env*", "baselines*", "agents*"])
    + ["crowrow_env.configs"],
    package_dir={"crowrow_env.configs": "configs"},
    package_data={"crowrow_env": ["sim/assets/*"],
                  "agents": ["checkpoints/*"],
                  "crowrow_env.configs": ["*.yaml", "*/*.yaml", "*/*/*.yaml"]},
    include_package_data=False,
)
