//! ROS 2 names and rmw_zenoh's key expressions (ros2/rmw_zenoh,
//! `docs/design.md` and `rmw_zenoh_cpp/src/detail/liveliness_utils.cpp`):
//! - a topic's data travels on `<domain>/<topic without its leading
//!   slash>/<pkg>::msg::dds_::<Name>_/<RIHS01 hash>`;
//! - each node and each publisher or subscription is announced by a
//!   liveliness token, `@ros2_lv/<domain>/<session id>/<node id>/<entity
//!   id>/<NN|MP|MS>/<enclave>/<namespace>/<node>` and for an endpoint
//!   `/<topic>/<type>/<hash>/<qos>`, every `/` inside a part written `%`;
//! - an endpoint's gid is the XXH3-128 of its token, low 64 bits first,
//!   each little endian.
//!
//! Names follow ROS 2's rules (rmw's `rmw_validate_node_name`,
//! `rmw_validate_namespace`, `rmw_validate_full_topic_name`): a node name is
//! letters, digits and `_`, not starting with a digit; a namespace is `/`
//! or `/`-separated tokens of the same characters, none starting with a
//! digit.

use crate::error::{Error, Result};

/// The longest node name rmw takes.
const MAX_NODE_NAME: usize = 255;

fn is_token(t: &str) -> bool {
    !t.is_empty() && !t.starts_with(|c: char| c.is_ascii_digit()) && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Checks a node name.
///
/// # Errors
/// When it is not a ROS 2 node name; the error says why.
pub fn validate_node_name(name: &str) -> Result<()> {
    let bad = |why: &str| Err(Error::InvalidParameter(format!("ROS 2 node name {name:?}: {why}")));
    if name.is_empty() {
        return bad("empty");
    }
    if name.len() > MAX_NODE_NAME {
        return bad(&format!("longer than {MAX_NODE_NAME} characters"));
    }
    if name.starts_with(|c: char| c.is_ascii_digit()) {
        return bad("starts with a digit");
    }
    if !is_token(name) {
        return bad("may hold only letters, digits and _");
    }
    Ok(())
}

/// Checks a namespace and gives it in its usual form (`/` or `/a/b`; a
/// relative `a/b` is taken from the root, as `ROS_NAMESPACE` is).
///
/// # Errors
/// When it is not a ROS 2 namespace.
pub fn validate_namespace(ns: &str) -> Result<String> {
    let full = if ns.starts_with('/') { ns.to_string() } else { format!("/{ns}") };
    if full == "/" {
        return Ok(full);
    }
    let bad = |why: &str| Err(Error::InvalidParameter(format!("ROS 2 namespace {ns:?}: {why}")));
    if full.ends_with('/') {
        return bad("ends with /");
    }
    for token in full[1..].split('/') {
        if token.is_empty() {
            return bad("has an empty part (//)");
        }
        if !is_token(token) {
            return bad(&format!("part {token:?} is not letters, digits and _ (not starting with a digit)"));
        }
    }
    Ok(full)
}

/// A relative topic (`codewheel/joint_states`) in `namespace`, or an
/// absolute one (`/tf`) as it is.
pub fn resolve_topic(namespace: &str, topic: &str) -> String {
    match (topic.starts_with('/'), namespace) {
        (true, _) => topic.to_string(),
        (false, "/") => format!("/{topic}"),
        (false, ns) => format!("{ns}/{topic}"),
    }
}

/// Checks a fully qualified topic name.
///
/// # Errors
/// When it is not one.
pub fn validate_topic(topic: &str) -> Result<()> {
    let ok = topic.len() > 1 && topic.starts_with('/') && !topic.ends_with('/') && topic[1..].split('/').all(is_token);
    if ok {
        Ok(())
    } else {
        Err(Error::InvalidParameter(format!(
            "ROS 2 topic {topic:?}: not a full topic name (/ then /-separated parts of letters, digits and _, none starting with a digit)"
        )))
    }
}

/// `pkg/msg/Name` as rmw_zenoh names it on the wire: `pkg::msg::dds_::Name_`.
pub fn dds_type_name(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((ns, name)) => format!("{}::dds_::{name}_", ns.replace('/', "::")),
        None => format!("dds_::{type_name}_"),
    }
}

/// The data key of a topic (fully qualified) of a type with its hash.
pub fn topic_key(domain: u32, topic: &str, type_name: &str, type_hash: &str) -> String {
    format!("{domain}/{}/{}/{type_hash}", topic.trim_matches('/'), dds_type_name(type_name))
}

fn mangle(s: &str) -> String {
    s.replace('/', "%")
}

/// ROS 2's QoS of an endpoint, as far as codewheel's topics need.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qos {
    /// Reliable (else best effort).
    pub reliable: bool,
    /// Keep-last depth.
    pub depth: u32,
    /// Transient local (else volatile).
    pub transient_local: bool,
}

impl Qos {
    /// Reliable, volatile, keep last `depth`: ROS 2's default for state.
    pub const fn reliable(depth: u32) -> Self {
        Qos { reliable: true, depth, transient_local: false }
    }

    /// Best effort, volatile, keep last `depth`: ROS 2's sensor-data profile.
    pub const fn best_effort(depth: u32) -> Self {
        Qos { reliable: false, depth, transient_local: false }
    }

    /// The QoS part of a liveliness token (`qos_to_keyexpr`): reliability,
    /// durability, `history,depth`, deadline, lifespan and liveliness, each
    /// left empty where it is rmw_zenoh's default (reliable, volatile, keep
    /// last 42, no deadline or lifespan, automatic liveliness).
    pub fn token_part(&self) -> String {
        let reliability = if self.reliable { String::new() } else { "2".into() };
        let durability = if self.transient_local { "1".to_string() } else { String::new() };
        let depth = if self.depth == 42 { String::new() } else { self.depth.to_string() };
        format!("{reliability}:{durability}:,{depth}:,:,:,,")
    }
}

/// What a liveliness token announces.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EntityKind {
    /// A node.
    Node,
    /// A publisher.
    Publisher,
    /// A subscription.
    Subscription,
}

/// The node a token belongs to.
#[derive(Clone, Debug)]
pub struct NodeInfo {
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The Zenoh session's id, as Zenoh writes it.
    pub zid: String,
    /// The node's id in its session.
    pub node_id: u64,
    /// The namespace (`/` or `/a/b`).
    pub namespace: String,
    /// The node name.
    pub name: String,
}

/// An endpoint's topic, type and QoS.
#[derive(Clone, Debug)]
pub struct TopicInfo<'a> {
    /// The fully qualified topic.
    pub topic: &'a str,
    /// `pkg/msg/Name`.
    pub type_name: &'a str,
    /// Its RIHS01 hash.
    pub type_hash: &'a str,
    /// Its QoS.
    pub qos: Qos,
}

/// The liveliness token of a node (`endpoint` `None`, id the node's) or of
/// one of its endpoints.
pub fn liveliness_token(node: &NodeInfo, id: u64, kind: EntityKind, endpoint: Option<&TopicInfo<'_>>) -> String {
    let kind = match kind {
        EntityKind::Node => "NN",
        EntityKind::Publisher => "MP",
        EntityKind::Subscription => "MS",
    };
    // The enclave is rcl's default, `/`.
    let mut key = format!("@ros2_lv/{}/{}/{}/{id}/{kind}/%/{}/{}", node.domain, node.zid, node.node_id, mangle(&node.namespace), node.name);
    if let Some(t) = endpoint {
        key += &format!("/{}/{}/{}/{}", mangle(t.topic), dds_type_name(t.type_name), t.type_hash, t.qos.token_part());
    }
    key
}

/// An endpoint's gid: the XXH3-128 of its liveliness token, the low and
/// then the high 64 bits, each little endian.
pub fn gid(token: &str) -> [u8; 16] {
    let h = xxhash_rust::xxh3::xxh3_128(token.as_bytes());
    let mut out = [0u8; 16];
    out[..8].copy_from_slice(&(h as u64).to_le_bytes());
    out[8..].copy_from_slice(&((h >> 64) as u64).to_le_bytes());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const STRING_HASH: &str = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18";

    #[test]
    fn keys_and_tokens_are_rmw_zenohs_design_documents_examples() {
        // ros2/rmw_zenoh docs/design.md: the data keys and a publisher's token.
        assert_eq!(
            topic_key(0, "/robot1/chatter", "std_msgs/msg/String", STRING_HASH),
            format!("0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}")
        );
        let node = NodeInfo {
            domain: 2,
            zid: "8b20917502ee955ac4476e0266340d5c".into(),
            node_id: 0,
            namespace: "/".into(),
            name: "talker".into(),
        };
        let t = TopicInfo { topic: "/chatter", type_name: "std_msgs/msg/String", type_hash: STRING_HASH, qos: Qos::reliable(7) };
        assert_eq!(
            liveliness_token(&node, 10, EntityKind::Publisher, Some(&t)),
            format!("@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,")
        );
        // The gid of that token, as the system's libxxhash (XXH3_128bits) gives it.
        let token = liveliness_token(&node, 10, EntityKind::Publisher, Some(&t));
        let hex: String = gid(&token).iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(hex, "ac170f31eadcd9ff0cd86d7a17907d1c");
        let listener = NodeInfo { zid: "aac3178e146ba6f1fc6e6a4085e77f21".into(), name: "listener".into(), ..node };
        assert_eq!(
            liveliness_token(&listener, 0, EntityKind::Node, None),
            "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
        );
    }

    #[test]
    fn qos_parts_leave_rmw_zenohs_defaults_empty() {
        assert_eq!(Qos::reliable(10).token_part(), "::,10:,:,:,,");
        assert_eq!(Qos::best_effort(5).token_part(), "2::,5:,:,:,,");
        assert_eq!(Qos { reliable: true, depth: 1, transient_local: true }.token_part(), ":1:,1:,:,:,,");
        assert_eq!(Qos::reliable(42).token_part(), "::,:,:,:,,");
    }

    #[test]
    fn the_gid_is_xxh3_128_low_half_first() {
        // XXH3-128 of "" is 99aa06d3014798d86001c324468d497f (xxHash's own test vector, high then low).
        let g = gid("");
        assert_eq!(&g[..8], &0x6001c324468d497fu64.to_le_bytes());
        assert_eq!(&g[8..], &0x99aa06d3014798d8u64.to_le_bytes());
    }

    #[test]
    fn names_follow_ros_2s_rules() {
        assert!(validate_node_name("codewheel").is_ok());
        for bad in ["", "1node", "a-b", "a/b", "a b"] {
            assert!(validate_node_name(bad).is_err(), "{bad:?}");
        }
        assert_eq!(validate_namespace("/").unwrap(), "/");
        assert_eq!(validate_namespace("lab/arena_1").unwrap(), "/lab/arena_1");
        for bad in ["/a/", "//a", "/a//b", "/1a", "/a-b"] {
            assert!(validate_namespace(bad).is_err(), "{bad:?}");
        }
        assert_eq!(resolve_topic("/", "codewheel/readings"), "/codewheel/readings");
        assert_eq!(resolve_topic("/lab", "codewheel/readings"), "/lab/codewheel/readings");
        assert_eq!(resolve_topic("/lab", "/tf"), "/tf");
        assert!(validate_topic("/codewheel/tags/m3_1").is_ok());
        assert!(validate_topic("/codewheel/tags/m3-1").is_err());
        assert_eq!(dds_type_name("sensor_msgs/msg/JointState"), "sensor_msgs::msg::dds_::JointState_");
    }
}
