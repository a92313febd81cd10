"""Report of a recorded run: PNG figures and a markdown/JSON summary from a rosbag2 MCAP bag.

Pure core (no rclpy): :func:`build_report` (``shimmy report BAG --out DIR``), the decoded series
(:class:`RunData`) and the figure panels (:class:`Panel`, :data:`DEFAULT_PANELS`).
"""

from shimmy_ros.report.build import ReportResult, build_report
from shimmy_ros.report.panels import DEFAULT_PANELS, Panel
from shimmy_ros.report.run_data import RunData, load_run_data

__all__ = ["DEFAULT_PANELS", "Panel", "ReportResult", "RunData", "build_report", "load_run_data"]
