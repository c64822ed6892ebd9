<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile of the twsbr processes (twsbr_common.qos.use_fastdds_profiles): the
     nodes, twsbr-launch, the tools, the tests.

     Participants receive their data over UDP (the unicast locators below), not over shared
     memory. Discovery keeps Fast DDS's locators (with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
     rmw_fastrtps gives it UDP only, with SUBNET it multicasts, with a discovery server it does
     not: a metatraffic locator list given here would change that). Fast DDS opens another
     participant's shared-memory port on its first send to it and checks the port's health
     first; a port whose listener is idle fails the check for up to a third of a second after
     each watchdog pass, and the sender then sleeps port_wait_timeout_ms (333 ms by default)
     holding its participant's send mutex: every write of that process waits, in rclpy with the
     GIL held. That was the real-time loop's 0.2-0.35 s outages in the fault suite (one run in
     about 40): a sleep catcher (LD_PRELOAD) counted 9 such 333 ms sleeps in the node processes
     of one pass of test/graph/test_fault_injection.py, and none with these locators (in that
     file and the controller-restart test). rmw_fastrtps still adds its shared-memory
     transport, so a process with Fast DDS's defaults (a stock ros2 CLI) is sent to over shared
     memory; twsbr's own processes are not. The cost: 5-14 % of the four-process lockstep
     throughput in two pairs of runs; composed nodes (one process) use no transport.

     Participants announce themselves every 200 ms instead of Fast DDS's default 3 s. A new
     participant (a restarted controller) is usually matched from its first announcements;
     when it is not, the graph's endpoints reach it only with a later periodic announcement,
     and the robot waited for that: bench/controller_startup.py measures both periods in one
     run (the README's startup-bench block). The lease (how long a silent participant counts
     as alive) stays at its default of 20 s.

     Reliable writers send a heartbeat every 100 ms instead of Fast DDS's default 3 s. A reader
     acknowledges samples, and asks for the ones it missed, only in reply to a heartbeat, so:
     a sample lost on the way to a busy recorder is resent within 100 ms (while it is still in
     the writer's keep-last history), and a node's wait at exit until its subscribers
     acknowledged everything takes milliseconds, not seconds.

     Everything else stays at the defaults; the ROS QoS of each topic still applies on top. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="twsbr_participant" is_default_profile="true">
      <rtps>
        <defaultUnicastLocatorList>
          <locator><udpv4/></locator>
        </defaultUnicastLocatorList>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>200000000</nanosec>
            </leaseAnnouncement>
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
