<?xml version="1.0" encoding="UTF-8" ?>
<!-- Optional Fast-DDS participant profile for gt nodes (README "Memory when a reader dies"):
     a participant announces itself every second and counts as gone after 3 s without an announcement
     (Fast-DDS's defaults: 3 s / 20 s). A reliable reader killed with -9 then stops holding the
     writers' histories of its peers after ~3 s instead of ~20 s (measured: tests/bench/bench_sim_memory.py;
     it did not reliably lower the sim's memory ceiling, so it is not the default).
     Use: export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/ros2_ws/fastdds_short_lease.xml (every node). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="gt_short_lease" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
