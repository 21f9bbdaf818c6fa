"""The package list for setuptools; everything else is in pyproject.toml.

``models/`` and ``scenes/`` (top level of the checkout) ship as the data-only subpackages
``lapservo.models`` and ``lapservo.scenes`` (``package-dir`` in pyproject.toml). pyproject's
``packages.find`` only finds packages under its ``where`` folders, so the list is made here:
every (namespace) package under ``src/`` as before, plus the two mapped folders.
"""

from setuptools import find_namespace_packages, setup

setup(
    packages=[
        *find_namespace_packages("src", include=["lapservo", "lapservo.*"]),
        "lapservo.models",
        "lapservo.scenes",
    ]
)
