"""Scene files (``*.toml``), shipped as package data ``lapservo.scenes`` (see lapservo.resources).

This folder is mapped into the package by ``package-dir`` in pyproject.toml; it holds no code.
"""
