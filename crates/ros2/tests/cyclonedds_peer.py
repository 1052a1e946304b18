"""A ROS 2 peer that is not ours: Eclipse Cyclone DDS (the PyPI `cyclonedds` package), speaking
`sensor_msgs/JointState` as a ROS 2 node does (topic `rt/<name>`, type
`sensor_msgs::msg::dds_::JointState_`, classic CDR).

    cyclonedds_peer.py listen TOPIC SECONDS      count the JointStates heard; print one JSON line
    cyclonedds_peer.py publish TOPIC SECONDS     publish a fixed JointState at 100 Hz

The tests of crates/ros2 run it inside their network namespace to check the wire types
against another DDS implementation.
"""

import json
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl.types import float64, int32, sequence, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


# What `publish` sends: a UR arm's joints out of order, with a gripper joint among them, so
# that the reader must map them by name.
PUBLISHED = {
    "wrist_3_joint": 0.6,
    "finger_joint": 0.04,
    "shoulder_pan_joint": 0.1,
    "elbow_joint": 0.3,
    "shoulder_lift_joint": -0.2,
    "wrist_2_joint": -0.5,
    "wrist_1_joint": 0.4,
}

# Reliable, classic CDR (XCDR1), as ROS 2's middleware writes.
QOS = Qos(
    Policy.Reliability.Reliable(duration(seconds=1)),
    Policy.History.KeepLast(10),
    Policy.DataRepresentation(use_cdrv0_representation=True),
)


def main(role, topic_name, seconds):
    participant = DomainParticipant(0)
    topic = Topic(participant, "rt" + topic_name, JointState, qos=QOS)
    deadline = time.monotonic() + seconds
    if role == "listen":
        reader = DataReader(participant, topic, qos=QOS)
        messages, names = 0, []
        while time.monotonic() < deadline:
            for sample in reader.take(N=100):
                messages += 1
                names = list(sample.name)
            time.sleep(0.005)
        print(json.dumps({"messages": messages, "names": names}))
    elif role == "publish":
        writer = DataWriter(participant, topic, qos=QOS)
        while time.monotonic() < deadline:
            now = time.time()
            writer.write(
                JointState(
                    header=Header(
                        stamp=Time(sec=int(now), nanosec=int((now % 1) * 1e9)),
                        frame_id="base",
                    ),
                    name=list(PUBLISHED),
                    position=list(PUBLISHED.values()),
                    velocity=[],
                    effort=[],
                )
            )
            time.sleep(0.01)
    else:
        raise SystemExit(f"unknown role {role!r}: listen or publish")


if __name__ == "__main__":
    if len(sys.argv) != 4:
        raise SystemExit(__doc__)
    main(sys.argv[1], sys.argv[2], float(sys.argv[3]))
