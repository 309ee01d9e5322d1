"""A deep Fast DDS shared-memory receive queue for the recorder's participant (a profile file
pointed to by the environment before rclpy starts)."""
import os
import tempfile
from pathlib import Path

# Fast DDS's shared-memory transport queues at most 512 incoming messages per participant port
# by default (~80 ms of the ~26 messages per 2 ms control step); a recorder starved of CPU for
# longer than that (2 cores shared by sim, controller and recorder) loses whole bursts, which the
# publishers' KEEP_LAST 10 history cannot resend. The recorder's own participant therefore gets
# a deep port queue and a larger segment (its publishers and QoS are unchanged).
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by ptc record: deep shared-memory receive queue for the recorder's participant -->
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
    </rtps>
  </participant>
</profiles>
"""
SHM_PORT_QUEUE = 16384          # messages (default 512)
SHM_SEGMENT = 16 * 1024 * 1024  # bytes (default 512 KiB)
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_deep_dds_queues() -> str | None:
    """Point this process's Fast DDS at :data:`FASTDDS_PROFILE` (before rclpy.init).

    Skipped when the user already chose a profile file or another RMW; returns the path used.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if any(os.environ.get(var) for var in PROFILE_VARS):
        return None
    text = FASTDDS_PROFILE.format(segment=SHM_SEGMENT, queue=SHM_PORT_QUEUE)
    path = Path(tempfile.gettempdir()) / f'ptc_record_fastdds_{os.getuid()}.xml'
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_name(f'{path.name}.{os.getpid()}')
        tmp.write_text(text)
        os.replace(tmp, path)
    for var in PROFILE_VARS:
        os.environ[var] = str(path)
    return str(path)
