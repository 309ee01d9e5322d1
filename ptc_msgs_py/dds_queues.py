"""The Fast DDS profile of ptc's participants (a file pointed to by the environment before rclpy
starts): a deep shared-memory receive queue, and prompt re-announcement for quick discovery."""
import os
import tempfile
from pathlib import Path

# Fast DDS's shared-memory transport queues at most 512 incoming messages per participant port
# by default (~80 ms of the ~26 messages per 2 ms control step); a recorder starved of CPU for
# longer than that (2 cores shared by sim, controller and recorder) loses whole bursts, which the
# publishers' KEEP_LAST 10 history cannot resend. The recorder's own participant therefore gets
# a deep port queue and a larger segment (its publishers and QoS are unchanged).
#
# Discovery (issue 20, measured with tcpdump on lo): with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# (unicast discovery) a new participant -- a `ptc goal` process -- announces itself, the running
# nodes answer at once with their DATA(p), but the newcomer, still initialising, does not act on
# that first answer: it discovers them only with their next periodic announcement, every 3 s by
# default, so a short-lived process waited 0-3 s (measured 0.0-2.8 s) before its publisher
# matched. Long-running ptc participants therefore re-announce every ANNOUNCE_PERIOD_NS (one
# ~500-byte datagram per initial-peer port, on loopback only); the lease stays Fast DDS's 20 s.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by ptc: deep shared-memory receive queue, re-announcement every {announce_ns} ns -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ptc_record_shm</transport_id>
      <type>SHM</type>
      <segment_size>{segment}</segment_size>
      <port_queue_capacity>{queue}</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>ptc_record_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ptc_record" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ptc_record_shm</transport_id>
        <transport_id>ptc_record_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>{announce_ns}</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""
SHM_PORT_QUEUE = 16384          # messages (default 512)
SHM_SEGMENT = 16 * 1024 * 1024  # bytes (default 512 KiB)
ANNOUNCE_PERIOD_NS = 250_000_000  # participant re-announcement period (Fast DDS default 3 s)
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_deep_dds_queues() -> str | None:
    """Point this process's Fast DDS at :data:`FASTDDS_PROFILE` (before rclpy.init).

    Skipped when the user already chose a profile file or another RMW; returns the path used.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if any(os.environ.get(var) for var in PROFILE_VARS):
        return None
    text = FASTDDS_PROFILE.format(segment=SHM_SEGMENT, queue=SHM_PORT_QUEUE,
                                  announce_ns=ANNOUNCE_PERIOD_NS)
    path = Path(tempfile.gettempdir()) / f'ptc_record_fastdds_{os.getuid()}.xml'
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_name(f'{path.name}.{os.getpid()}')
        tmp.write_text(text)
        os.replace(tmp, path)
    for var in PROFILE_VARS:
        os.environ[var] = str(path)
    return str(path)
