# The metadata lives in pyproject.toml; setup.py exists only because cffi's
# setuptools integration (cffi_modules) is a setup() keyword.
from setuptools import setup

setup(cffi_modules=["hybridiag/_build_core.py:ffibuilder", "hybridiag/_build_core.py:ffibuilder_d",
                    "hybridiag/formats/_build_text.py:ffibuilder"])
