<?xml version="1.0" encoding="UTF-8"?>
<!-- The node's Fast DDS profile in simulated time (time_mode:=sim, see docs/node.md): its writers
     send a heartbeat every 10 ms instead of every 3 s, so that waiting for a reliable subscriber's
     acknowledgements takes a few milliseconds, not seconds. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="geardyn_sim_time_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>10000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
