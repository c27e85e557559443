<?xml version="1.0" encoding="UTF-8" ?>
<!-- reisom's Fast DDS defaults (used unless FASTRTPS_/FASTDDS_DEFAULT_PROFILES_FILE is set): reliable writers
     send heartbeats every 50 ms instead of 3 s, so a lost fragment of a large message is repaired at once and
     acknowledgements come quickly (bag play -> record over loopback: 11 -> 71 MB/s measured). QoS policies
     (reliability, durability, history) still come from the nodes. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="reisom_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
  <data_reader profile_name="reisom_default_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>5000000</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
