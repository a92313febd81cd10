"""What a vehicle stack's own conftest.py needs for the harness's fixtures: one line."""

pytest_plugins = ["shimmy_ros.testing.pytest_plugin"]
