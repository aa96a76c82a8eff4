"""Every node's reliable writers send a HEARTBEAT every 0.1 s (the shipped Fast DDS profile).

A reliable Fast DDS reader that missed a sample delivers nothing after it until the gap is
repaired, and it asks for the repair only in answer to a writer's HEARTBEAT; with Fast DDS's
3 s default a recorder of a 1-3 s trial could end with none or one of a topic's messages
(issue 10, item 1). A writer learns that a sample was received from the same exchange, so
``Publisher.wait_for_all_acked`` after one publish lasts until the writer's next heartbeat:
a measurement of the period the middleware really applies.
"""
import json
import statistics
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from pneumatic_common import dds_profile
from ros_harness import ros_environment

PERIOD_S = 0.1
FAST_DDS_DEFAULT_PERIOD_S = 3.0
NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'

# A process that starts as every node does (node_runtime._init) and times, for each of 5
# messages, how long its reliable writer waits for the test's reader to acknowledge it.
PROBE = r'''
import json, time
import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from pneumatic_common import node_runtime
assert node_runtime._init('heartbeat_probe', []) is None
node = rclpy.create_node('heartbeat_probe')
publisher = node.create_publisher(String, 'heartbeat_probe',
                                  QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
while publisher.get_subscription_count() < 1:
    time.sleep(0.01)
waits = []
for i in range(5):
    publisher.publish(String(data=str(i)))
    start = time.monotonic()
    acked = publisher.wait_for_all_acked(Duration(seconds=10))
    waits.append(time.monotonic() - start if acked else None)
print(json.dumps(waits), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def test_the_shipped_profile_sets_a_100_ms_heartbeat_for_every_writer():
    root = ET.parse(dds_profile.DDS_PROFILE).getroot()
    writer = root.find(f'{NS}data_writer')
    assert writer.get('is_default_profile') == 'true'
    period = writer.find(f'{NS}times/{NS}heartbeatPeriod')
    seconds = int(period.find(f'{NS}sec').text) + int(period.find(f'{NS}nanosec').text) * 1e-9
    assert seconds == pytest.approx(PERIOD_S)


def test_nodes_use_the_profile_unless_the_user_configured_fast_dds(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    variable = dds_profile.DDS_PROFILE_VARIABLE
    env = {}
    dds_profile.use_project_dds_profile(env)
    assert env == {variable: str(dds_profile.DDS_PROFILE)}
    own = {variable: '/home/user/my_profile.xml'}
    dds_profile.use_project_dds_profile(own)
    assert own == {variable: '/home/user/my_profile.xml'}
    # Fast DDS also loads DEFAULT_FASTRTPS_PROFILES.xml from the working directory.
    (tmp_path / 'DEFAULT_FASTRTPS_PROFILES.xml').write_text('<profiles/>')
    env = {}
    dds_profile.use_project_dds_profile(env)
    assert env == {}


@pytest.mark.ros
def test_a_node_writer_asks_for_acknowledgement_within_the_period(ros, ros_domain, tmp_path):
    ros.node.create_subscription(String, 'heartbeat_probe', lambda message: None,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    env = ros_environment(ros_domain)
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)   # what a user's shell gives a node
    probe = subprocess.run([sys.executable, '-c', PROBE], env=env, cwd=tmp_path,
                           capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    waits = json.loads(probe.stdout.splitlines()[-1])
    assert None not in waits, waits
    print(f'acknowledged after {[round(wait, 3) for wait in waits]} s')
    # With Fast DDS's default every wait is ~3 s; at 0.1 s a loaded machine stays far below 1 s.
    assert statistics.median(waits) < FAST_DDS_DEFAULT_PERIOD_S / 3, waits
