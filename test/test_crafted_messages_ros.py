"""Crafted messages over real topics: refused at the cost of their size, not more.

A reference of 48 KB declaring 6000 joints and 1000 points used to make a controller
allocate its (4, points, joints) arrays before refusing it (issue 10, item 7).
The decoders' bounds are tested in src/pneumatic_common/test/test_cdr.py; this test checks
the node's peak memory (VmHWM) around one such message.
"""
import struct

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from trajectory_msgs.msg import JointTrajectory

from pneumatic_common import cdr, cdr_encode, contract

pytestmark = pytest.mark.ros

#: Growth of the node's peak memory a refused message may cause; the unbounded decoder
#: grew smc_node's by far more for the message below.
ALLOWED_GROWTH_KB = 8 * 1024


def crafted_reference(joints=6000, points=1000):
    """A JointTrajectory of ``joints`` empty joint names (length 0) and ``points`` points
    that hold no values: 48 KB."""
    return (cdr.CDR_LE_HEADER + b'\x00\x00' + struct.pack('<iII', 0, 0, 0)
            + struct.pack('<I', joints) + bytes(4 * joints)
            + struct.pack('<I', points) + bytes(24 * points))


def memory_kb(pid):
    """{'VmHWM': peak resident kB, 'VmRSS': resident kB} of process ``pid``."""
    fields = {}
    with open(f'/proc/{pid}/status', encoding='ascii') as status:
        for line in status:
            key, _, value = line.partition(':')
            if key in ('VmHWM', 'VmRSS'):
                fields[key] = int(value.split()[0])
    return fields


def test_a_crafted_reference_is_refused_without_growing_the_controller(ros, launch):
    counters = {}
    ros.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC, lambda msg: [
        counters.update({kv.key: kv.value for kv in s.values}) for s in msg.status
        if s.name == 'smc_node: control'], 10)
    publisher = ros.node.create_publisher(JointTrajectory, contract.REFERENCE_TOPIC,
                                          contract.reference_publisher_qos())
    controller = launch('pneumatic_controllers', 'smc_node')
    assert ros.spin_until(lambda: publisher.get_subscription_count() >= 1
                          and 'references_received' in counters, timeout=60), \
        controller.output()
    # A valid reference first: what decoding one costs once is in the idle figure.
    times = np.arange(101) * 1_000_000
    values = np.zeros((101, 1))
    publisher.publish(cdr_encode.encode_joint_trajectory(0, [contract.JOINT_NAME], times,
                                                  values, values, values, values))
    assert ros.spin_until(lambda: counters.get('references_received') == '1', timeout=20), \
        str(counters) + controller.output()
    idle = memory_kb(controller.pid)

    publisher.publish(crafted_reference())
    assert ros.spin_until(lambda: counters.get('references_rejected') == '1', timeout=20), \
        str(counters) + controller.output()
    after = memory_kb(controller.pid)
    print(f'smc_node VmHWM {idle["VmHWM"]} -> {after["VmHWM"]} kB, '
          f'VmRSS {idle["VmRSS"]} -> {after["VmRSS"]} kB')
    assert after['VmHWM'] - idle['VmHWM'] < ALLOWED_GROWTH_KB, (idle, after)
    assert counters.get('references_received') == '2'
    assert 'reference message rejected' in controller.output()
