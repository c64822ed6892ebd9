<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the twsbr node processes (twsbr_common.qos.use_fastdds_profiles).

     Reliable writers send a heartbeat every 100 ms instead of Fast DDS's default 3 s. A reader
     acknowledges samples, and asks for the ones it missed, only in reply to a heartbeat, so:
     a sample lost on the way to a busy recorder is resent within 100 ms (while it is still in
     the writer's keep-last history), and a node's wait at exit until its subscribers
     acknowledged everything takes milliseconds, not seconds.

     A participant announces itself every 500 ms instead of every 3 s. Two participants
     normally match from their first announcements; when one of them still misses the other's
     (a restarted controller: 8 of 20 restarts here, cause not found) it waits for the other's
     next periodic announcement: up to 3 s of a restarted controller without commands, against
     0.5 s now (bench/controller_startup.py, issue 15; every 1 s still left 5 of 20 restarts
     over 1 s). The cost is one small DATA(p) per peer every 500 ms; the lease (20 s) is
     unchanged.

     Everything else stays at the defaults; the ROS QoS of each topic still applies on top. -->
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
    <participant profile_name="twsbr_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
