//! A ROS 2 node without ROS: codewheel's topics published (and read back)
//! over rmw_zenoh, ROS 2's Zenoh middleware, with Zenoh's own crate. A stock
//! ROS 2 node running `RMW_IMPLEMENTATION=rmw_zenoh_cpp` sees the node and
//! its topics in `ros2 node list` and `ros2 topic list`, and echoes them.
//!
//! The protocol, as ros2/rmw_zenoh's `docs/design.md` and its sources
//! define it (docs/design.md of this project cites each part):
//! - [`names`]: the data keys, the liveliness tokens that announce the node
//!   and each endpoint with its QoS, the endpoints' gids, ROS 2's naming rules;
//! - [`typehash`]: the RIHS01 type hashes in every key, computed from the
//!   message definitions;
//! - [`attachment`]: the sequence number, source time and gid sent with
//!   every message;
//! - [`msg`]: the messages, CDR with its 4-byte header, and their schema texts;
//! - [`node`]: the Zenoh session (a peer that connects to a router, by
//!   default `tcp/localhost:7447`, multicast scouting off), publishers and
//!   subscriptions.

pub mod attachment;
pub mod msg;
pub mod names;
pub mod node;
pub mod typehash;

use msg as ros;

/// A message type: its name and its `ros2msg` definition with the types it uses.
#[derive(Clone, Copy, Debug)]
pub struct MessageType {
    /// `pkg/msg/Name`.
    pub name: &'static str,
    /// The definition (as MCAP's `ros2msg` schema).
    pub schema: fn() -> String,
}

impl MessageType {
    /// The RIHS01 hash of the type.
    pub fn hash(&self) -> String {
        // The definitions are this crate's own and parse (tested).
        typehash::rihs01(self.name, &(self.schema)()).unwrap_or_else(|e| format!("RIHS01_unparsed: {e}"))
    }
}

/// `sensor_msgs/msg/JointState`.
pub const JOINT_STATE: MessageType = MessageType { name: "sensor_msgs/msg/JointState", schema: ros::joint_state_schema };
/// `geometry_msgs/msg/PoseStamped`.
pub const POSE_STAMPED: MessageType = MessageType { name: "geometry_msgs/msg/PoseStamped", schema: ros::pose_stamped_schema };
/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: MessageType = MessageType { name: "tf2_msgs/msg/TFMessage", schema: ros::tf_message_schema };
/// `std_msgs/msg/String`.
pub const STRING: MessageType = MessageType { name: "std_msgs/msg/String", schema: ros::string_schema };
/// `sensor_msgs/msg/CompressedImage`.
pub const COMPRESSED_IMAGE: MessageType = MessageType { name: "sensor_msgs/msg/CompressedImage", schema: ros::compressed_image_schema };

/// Every type codewheel publishes.
pub const MESSAGE_TYPES: [MessageType; 5] = [JOINT_STATE, POSE_STAMPED, TF_MESSAGE, STRING, COMPRESSED_IMAGE];

/// The domain in `ROS_DOMAIN_ID` (0 when unset or empty).
///
/// # Errors
/// When it is set to anything but a number of 0 to 232.
pub fn domain_from_env() -> crate::Result<u32> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v.trim().parse::<u32>().ok().filter(|d| *d <= 232).ok_or_else(|| {
            crate::Error::InvalidParameter(format!("ROS_DOMAIN_ID {v:?} is not a domain: ROS 2 takes a number of 0 to 232"))
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each type's hash as ROS 2 publishes it (Jazzy's share/<pkg>/msg/<Name>.json
    /// and live rmw_zenoh keys), the same that the `rosbags` package computes
    /// (tests/ros2.rs asks it too).
    #[test]
    fn type_hashes_are_the_ones_ros_2_publishes() {
        let want = [
            (JOINT_STATE, "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"),
            (POSE_STAMPED, "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"),
            (TF_MESSAGE, "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"),
            (STRING, "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"),
            (COMPRESSED_IMAGE, "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a"),
        ];
        for (t, hash) in want {
            assert_eq!(t.hash(), hash, "{}", t.name);
        }
    }
}
