<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the twsbr node processes (twsbr_common.qos.use_fastdds_profiles).

     Reliable writers send a heartbeat every 100 ms instead of Fast DDS's default 3 s. A reader
     acknowledges samples, and asks for the ones it missed, only in reply to a heartbeat, so:
     a sample lost on the way to a busy recorder is resent within 100 ms (while it is still in
     the writer's keep-last history), and a node's wait at exit until its subscribers
     acknowledged everything takes milliseconds, not seconds.

     Participants announce themselves 20 times 100 ms apart when they start (default: 5), then
     every 0.5 s (default: 3 s). A node restarted on a running graph (a killed controller
     started again) otherwise waited, in about one start in three here, for the next 3 s
     announcement before it was matched: bench/controller_startup.py measured first commands
     of nine restarts up to 4.37 s after the process start (median 1.85 s), and at most 1.59 s
     (median 1.19 s) with these settings. The lease (20 s) is the default. Everything else stays at the defaults; the ROS QoS of each topic
     still applies on top. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="twsbr_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
            <initialAnnouncements>
              <count>20</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="twsbr_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
