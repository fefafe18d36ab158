"""Logs in and out: importers (ROS 1 / ROS 2 bags via rosbags, CSV, TUM) that turn
other formats into graphnav run logs, and the exporter (ROS 2 MCAP / ROS 1 bag) that
turns run logs into the ecosystem's. Only this package imports rosbags or mcap.

* :mod:`graphnav.io.topic_map`: the ``--map`` file (roles, options), role rules;
* :mod:`graphnav.io.bag_import`: reading bags into per-role streams;
* :mod:`graphnav.io.ros_fields`: covariances, quaternions and the IMU mount of messages;
* :mod:`graphnav.io.gps`: GPS fixes -> local east-north positions;
* :mod:`graphnav.io.streams`: streams -> run-log samples, stamp checks, atomic writing;
* :mod:`graphnav.io.import_overlay`: the config overlay an import writes beside its log;
* :mod:`graphnav.io.tabular`: CSV and TUM import;
* :mod:`graphnav.io.export`: run log -> bag.
"""

__all__: list[str] = []
