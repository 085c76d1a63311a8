"""A run as robotics tools open it: MCAP files for Foxglove and ROS 2, and a live Foxglove view.

One run, recorded or live, is a :class:`~colony.logs.steps.Scene` (the map, the robots, the
unit) and a stream of :class:`~colony.logs.steps.StepRows` (each step's readings, commanded
wheel speeds, poses, the link's view). :mod:`colony.logs.foxglove_messages` turns them into
Foxglove's messages, for an MCAP file and the live server alike; :mod:`colony.logs.ros2_messages`
into ROS 2 messages in CDR. The channels, one table for both (:mod:`colony.logs.topics`):

=================================  ===========================================  ===========================
topic                              Foxglove schema                              ROS 2 type
=================================  ===========================================  ===========================
``/robot_<id>/scan``               ``foxglove.LaserScan``                       ``sensor_msgs/msg/LaserScan``
``/robot_<id>/pose`` (simulation)  ``foxglove.PoseInFrame`` in ``map``          ``geometry_msgs/msg/PoseStamped``
``/robot_<id>/pose_dead_reckoned`` the same, in ``robot_<id>/odom`` (robots)    the same
``/robot_<id>/wheel_speeds``       ``foxglove.JointStates``                     ``sensor_msgs/msg/JointState``
``/tf``                            ``foxglove.FrameTransforms``                 ``tf2_msgs/msg/TFMessage``
``/tf_static`` (robots, placed)    ``foxglove.FrameTransforms``                 ``tf2_msgs/msg/TFMessage``
``/map``                           ``foxglove.Grid``                            ``nav_msgs/msg/OccupancyGrid``
``/diagnostics`` (robots)          ``colony.DiagnosticArray`` (JSON)            ``diagnostic_msgs/msg/DiagnosticArray``
=================================  ===========================================  ===========================

Lengths are metres and angles radians (REP 103): a simulated world unit is taken as a metre, a
robot recording's as its ``cell_mm``. Scans sweep counter-clockwise from -45 to +45 degrees
(7 rays, 15 degrees apart) in ``robot_<id>/base_link``. ``/tf_static`` holds ``map`` ->
``robot_<id>/odom`` (REP 105) for each robot whose start pose the run knows (mock robots, a calibration
arena) and who stood still until its first odometry reading; no other is invented. The message builders, the MCAP export
and the live view need the ``logs`` extra (``pip install -e '.[logs]'`` from a checkout); the
rest (:mod:`~colony.logs.link_view`, :mod:`~colony.logs.odometry`, :mod:`~colony.logs.steps`)
needs nothing beyond colony.
"""
