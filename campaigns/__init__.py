"""Data package ``hneuro.campaigns``: the campaign specs (*.toml). No code.

This file exists because setuptools' editable install cannot import a namespace package mapped
with package-dir below a regular package, and importlib.resources needs the package importable.
Look files up via :mod:`hneuro.io.bundled`. The measured *_report.md are not installed.
"""
