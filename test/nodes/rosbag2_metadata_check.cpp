// Read a rosbag2 metadata.yaml with yaml-cpp the way rosbag2 (Jazzy, version 9) decodes it:
// every field it reads must be present with the type it converts to. Prints a summary line
// and exits 0, or prints the first problem and exits 1. Used by test/nodes/test_recorder_gui.py
// (ros2 bag info is not installed on this machine; rosbag2 parses metadata with yaml-cpp).
#include <yaml-cpp/yaml.h>

#include <cstdint>
#include <iostream>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

namespace
{

void need(bool ok, const std::string & what)
{
  if (!ok) {
    throw std::runtime_error(what);
  }
}

uint64_t ns(const YAML::Node & node, const char * key)
{
  return node[key].as<uint64_t>();
}

void check_time(const YAML::Node & node, const std::string & where)
{
  need(node.IsMap(), where + ": not a mapping");
  if (node["nanoseconds"]) {
    ns(node, "nanoseconds");
  } else {
    ns(node, "nanoseconds_since_epoch");
  }
}

void check_qos(const YAML::Node & qos, const std::string & where)
{
  // Version 9 stores the offered QoS profiles as a sequence of mappings (enum names).
  need(qos.IsSequence(), where + ": offered_qos_profiles is not a sequence");
  const std::set<std::string> history{"system_default", "keep_last", "keep_all", "unknown"};
  const std::set<std::string> reliability{"system_default", "reliable", "best_effort",
    "unknown", "best_available"};
  const std::set<std::string> durability{"system_default", "transient_local", "volatile",
    "unknown", "best_available"};
  const std::set<std::string> liveliness{"system_default", "automatic", "manual_by_topic",
    "unknown", "best_available"};
  for (const auto & p : qos) {
    need(history.count(p["history"].as<std::string>()) == 1, where + ": history");
    p["depth"].as<uint64_t>();
    need(reliability.count(p["reliability"].as<std::string>()) == 1, where + ": reliability");
    need(durability.count(p["durability"].as<std::string>()) == 1, where + ": durability");
    need(liveliness.count(p["liveliness"].as<std::string>()) == 1, where + ": liveliness");
    for (const char * key : {"deadline", "lifespan", "liveliness_lease_duration"}) {
      p[key]["sec"].as<int64_t>();
      p[key]["nsec"].as<int64_t>();
    }
    p["avoid_ros_namespace_conventions"].as<bool>();
  }
}

}  // namespace

int main(int argc, char ** argv)
{
  if (argc != 2) {
    std::cerr << "usage: " << argv[0] << " metadata.yaml\n";
    return 2;
  }
  try {
    const YAML::Node root = YAML::LoadFile(argv[1]);
    const YAML::Node info = root["rosbag2_bagfile_information"];
    need(info.IsMap(), "no rosbag2_bagfile_information mapping");
    const int version = info["version"].as<int>();
    need(version == 9, "version is not 9");
    const std::string storage = info["storage_identifier"].as<std::string>();
    check_time(info["duration"], "duration");
    check_time(info["starting_time"], "starting_time");
    const uint64_t count = info["message_count"].as<uint64_t>();
    uint64_t topic_sum = 0;
    const YAML::Node topics = info["topics_with_message_count"];
    need(topics.IsSequence(), "topics_with_message_count is not a sequence");
    for (const auto & t : topics) {
      const YAML::Node meta = t["topic_metadata"];
      const std::string name = meta["name"].as<std::string>();
      meta["type"].as<std::string>();
      need(meta["serialization_format"].as<std::string>() == "cdr", name + ": not cdr");
      check_qos(meta["offered_qos_profiles"], name);
      meta["type_description_hash"].as<std::string>();
      topic_sum += t["message_count"].as<uint64_t>();
    }
    need(topic_sum == count, "topic message counts do not add up to message_count");
    const auto paths = info["relative_file_paths"].as<std::vector<std::string>>();
    info["compression_format"].as<std::string>();
    info["compression_mode"].as<std::string>();
    const YAML::Node files = info["files"];
    need(files.IsSequence() && files.size() == paths.size(), "files does not match the paths");
    uint64_t file_sum = 0;
    for (std::size_t i = 0; i < files.size(); ++i) {
      need(files[i]["path"].as<std::string>() == paths[i], "files[i].path != path i");
      check_time(files[i]["starting_time"], "files.starting_time");
      check_time(files[i]["duration"], "files.duration");
      file_sum += files[i]["message_count"].as<uint64_t>();
    }
    need(file_sum == count, "file message counts do not add up to message_count");
    std::unordered_map<std::string, std::string> custom;
    const YAML::Node cd = info["custom_data"];
    need(cd.IsDefined() && (cd.IsMap() || cd.IsNull()), "custom_data is not a mapping");
    for (auto it = cd.begin(); it != cd.end(); ++it) {
      custom.emplace(it->first.as<std::string>(), it->second.as<std::string>());
    }
    const std::string distro = info["ros_distro"].as<std::string>();
    std::cout << "ok version " << version << " " << storage << " " << count << " messages "
              << topics.size() << " topics " << paths.size() << " files " << custom.size()
              << " custom " << distro << "\n";
  } catch (const std::exception & exc) {
    std::cout << "error: " << exc.what() << "\n";
    return 1;
  }
  return 0;
}
