<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the twsbr node processes (twsbr_common.qos.use_fastdds_profiles).

     Reliable writers send a heartbeat every 100 ms instead of Fast DDS's default 3 s. A reader
     acknowledges samples, and asks for the ones it missed, only in reply to a heartbeat, so:
     a sample lost on the way to a busy recorder is resent within 100 ms (while it is still in
     the writer's keep-last history), and a node's wait at exit until its subscribers
     acknowledged everything takes milliseconds, not seconds. Everything else stays at the
     defaults; the ROS QoS of each topic still applies on top. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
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
