<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of every trial node (run_trial and the launch file set
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE to this file unless either is
  set already). Only discovery timing differs from the defaults:
  - initialAnnouncements 10 x 20 ms (default 5 x 100 ms): a new participant, e.g. a respawned
    planner, announces itself densely in its first 0.2 s;
  - leaseAnnouncement 0.25 s (default 3 s): the periodic announcement that lets peers which
    missed the initial burst (busy, or themselves still starting) find it within ~0.25 s;
  - leaseDuration 3 s (default 20 s): a killed participant is forgotten after 3 s. It must stay
    well above leaseAnnouncement.
  Measured in docs/reliability.md ("Respawn") and docs/benchmarks.md (its CPU cost).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="tracker_planner_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>20000000</nanosec></period>
          </initialAnnouncements>
          <leaseDuration><sec>3</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
