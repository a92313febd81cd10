"""Examples of testing a vehicle stack against shimmy_ros (not installed with the package).

A package, so that its conftest.py is imported as ``examples.conftest`` and does not take the module
name ``conftest`` the project's test/ imports from when pytest collects both directories.
"""
