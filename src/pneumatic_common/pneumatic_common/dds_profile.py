"""The project's Fast DDS profile (fastdds_profile.xml beside this module), for every node.

A reliable reader that missed a sample delivers nothing after it until the gap is repaired,
and it asks for the repair only in answer to a writer's HEARTBEAT: 3 s apart by Fast DDS's
default, longer than a short trial. The profile gives every DataWriter a heartbeat every
0.1 s; rmw_fastrtps starts each writer from the default profile and sets only the ROS QoS
on it (docs/interfaces.md, QoS).
"""
import os
from typing import MutableMapping, Optional

#: Fast DDS (2.x) reads its XML profiles from the file this variable names.
DDS_PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: The project's Fast DDS profile: every DataWriter sends a HEARTBEAT every 0.1 s.
DDS_PROFILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'fastdds_profile.xml')
#: Fast DDS also loads this file from the working directory when it exists.
CWD_PROFILE = 'DEFAULT_FASTRTPS_PROFILES.xml'


def use_project_dds_profile(environ: Optional[MutableMapping[str, str]] = None) -> None:
    """Point Fast DDS at :data:`DDS_PROFILE` in ``environ`` (default ``os.environ``) unless
    the user configured Fast DDS (the variable set, or a DEFAULT_FASTRTPS_PROFILES.xml in
    the working directory). Call before rclpy.init: the middleware reads it then."""
    environ = os.environ if environ is None else environ
    if DDS_PROFILE_VARIABLE in environ or os.path.exists(CWD_PROFILE):
        return
    environ[DDS_PROFILE_VARIABLE] = DDS_PROFILE
