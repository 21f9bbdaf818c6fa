"""MJCF models and assets, shipped as package data ``lapservo.models`` (see lapservo.resources).

This folder is mapped into the package by ``package-dir`` in pyproject.toml; it holds no code.
"""
