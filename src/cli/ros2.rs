//! The ROS 2 flags of `read` and the `codewheel echo` subcommand: codewheel's
//! topics over rmw_zenoh ([`codewheel::ros2`]), published and read back.

use super::numbers::{number, TIMEOUT_S};
use anyhow::{bail, Context, Result};
use clap::Args;
use codewheel::output::ros2::{Ros2Options, IMAGE, JOINT_STATES, READINGS, STATE_QOS, TAGS, TF, WORLD};
use codewheel::ros2::msg::CdrReader;
use codewheel::ros2::names;
use codewheel::ros2::node::{Node, ZenohOptions};
use codewheel::ros2::{MessageType, COMPRESSED_IMAGE, JOINT_STATE, POSE_STAMPED, STRING, TF_MESSAGE};
use std::time::{Duration, Instant};

/// The namespace of a node given none.
const ROOT_NAMESPACE: &str = "/";
/// The node name of `read --ros2` given none.
const DEFAULT_NODE: &str = "codewheel";

/// How to reach the other ROS 2 nodes (shared by `read --ros2` and `echo`).
#[derive(Args, Debug, Clone)]
pub struct ZenohArgs {
    /// A Zenoh endpoint to connect to, tcp/HOST:PORT (repeatable). Default:
    /// tcp/localhost:7447, where rmw_zenoh's router (`ros2 run rmw_zenoh_cpp
    /// rmw_zenohd`) or any zenohd listens. Multicast scouting is off.
    #[arg(long = "zenoh-connect", value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh endpoint to listen on for other nodes (repeatable). `read`
    /// listens on tcp/localhost:0 by default (a free port on the loopback
    /// address, as rmw_zenoh's nodes); `echo` is a client of its router;
    /// `fuse` given one is a peer the readers reach directly, with no router.
    #[arg(long = "zenoh-listen", value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// The node's namespace (ROS 2's rules: / or /a/b). The topics but /tf are in it.
    #[arg(long = "ros2-namespace", value_name = "NS", default_value = ROOT_NAMESPACE)]
    pub(super) namespace: String,
}

impl ZenohArgs {
    /// Whether endpoints to listen on were given.
    pub(super) fn listens(&self) -> bool {
        !self.listen.is_empty()
    }

    pub(super) fn zenoh(&self, client: bool) -> Result<ZenohOptions> {
        if client && !self.listen.is_empty() {
            bail!("--zenoh-listen: echo and fuse are clients of the router they connect to, and listen on nothing");
        }
        let options = ZenohOptions { connect: self.connect.clone(), listen: self.listen.clone(), client };
        options.validate()?;
        Ok(options)
    }
}

/// `read`'s ROS 2 flags.
#[derive(Args, Debug)]
pub struct Ros2Args {
    /// Publish live as a ROS 2 node over rmw_zenoh (no ROS installation
    /// needed): /codewheel/joint_states (sensor_msgs/msg/JointState),
    /// /codewheel/tags/<robot> (geometry_msgs/msg/PoseStamped), /tf
    /// (tf2_msgs/msg/TFMessage), /codewheel/readings (std_msgs/msg/String),
    /// and with --annotate /codewheel/image_annotated
    /// (sensor_msgs/msg/CompressedImage). ROS_DOMAIN_ID is honoured.
    #[arg(long)]
    ros2: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// The node's name.
    #[arg(long = "ros2-node", value_name = "NAME", default_value = DEFAULT_NODE)]
    node: String,
    /// The camera frame of the poses, /tf and the images (default: the
    /// calibration's camera_name).
    #[arg(long = "frame-id", value_name = "FRAME")]
    frame_id: Option<String>,
    /// Wait up to this long for a subscriber of /codewheel/readings (a
    /// `fuse` or `echo`) before reading the first frame: a recorded clip
    /// then loses none of its frames to the subscriber's late start.
    #[arg(long = "ros2-wait", value_name = "SECONDS", value_parser = number(TIMEOUT_S))]
    wait: Option<f64>,
}

impl Ros2Args {
    /// The node's settings when `--ros2` is given, every name checked.
    ///
    /// # Errors
    /// When a name, an endpoint or `ROS_DOMAIN_ID` is bad, or a ROS 2 flag
    /// comes without `--ros2`.
    pub fn options(&self, camera_name: &str, images: bool) -> Result<Option<Ros2Options>> {
        if !self.ros2 {
            let given = !self.zenoh.connect.is_empty()
                || !self.zenoh.listen.is_empty()
                || self.zenoh.namespace != ROOT_NAMESPACE
                || self.node != DEFAULT_NODE
                || self.frame_id.is_some()
                || self.wait.is_some();
            if given {
                bail!("--zenoh-connect, --zenoh-listen, --ros2-namespace, --ros2-node, --frame-id and --ros2-wait need --ros2");
            }
            return Ok(None);
        }
        names::validate_node_name(&self.node).context("--ros2-node")?;
        let namespace = names::validate_namespace(&self.zenoh.namespace).context("--ros2-namespace")?;
        let frame_id = self.frame_id.clone().unwrap_or_else(|| camera_name.to_string());
        if frame_id.is_empty() {
            bail!("--frame-id: the camera frame needs a name (the calibration's camera_name is empty)");
        }
        Ok(Some(Ros2Options {
            zenoh: self.zenoh.zenoh(false)?,
            domain: codewheel::ros2::domain_from_env()?,
            namespace,
            node: self.node.clone(),
            frame_id,
            images,
            wait_for_subscriber: self.wait.map(Duration::from_secs_f64),
            placement: None,
        }))
    }
}

/// `codewheel echo`.
#[derive(Args, Debug)]
pub struct EchoArgs {
    /// The topic: /codewheel/readings (each readings line as it is),
    /// /codewheel/joint_states, /codewheel/tags/<robot> (or
    /// /codewheel/tags/* for every robot), /codewheel/world/<robot> (a
    /// located camera's or `fuse`'s), /tf, /codewheel/image_annotated
    /// (its stamp and size). Relative names are in --ros2-namespace.
    #[arg(default_value = "/codewheel/readings")]
    topic: String,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// Stop after this many messages.
    #[arg(long)]
    count: Option<u64>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS", value_parser = number(TIMEOUT_S))]
    timeout: Option<f64>,
}

/// The type of one of codewheel's topics (relative to the namespace, or absolute).
fn topic_type(topic: &str, namespace: &str) -> Option<MessageType> {
    let full = |t: &str| names::resolve_topic(namespace, t);
    let topic = names::resolve_topic(namespace, topic);
    if topic == full(JOINT_STATES) {
        Some(JOINT_STATE)
    } else if topic == full(READINGS) {
        Some(STRING)
    } else if topic == TF {
        Some(TF_MESSAGE)
    } else if topic == full(IMAGE) {
        Some(COMPRESSED_IMAGE)
    } else if [TAGS, WORLD].iter().any(|p| topic.strip_prefix(&format!("{}/", full(p))).is_some_and(|r| !r.is_empty() && !r.contains('/')))
    {
        Some(POSE_STAMPED)
    } else {
        None
    }
}

fn stamp_json(t: codewheel::ros2::msg::Time) -> serde_json::Value {
    serde_json::json!({"sec": t.sec, "nanosec": t.nanosec})
}

/// One message as the JSON line `echo` prints.
fn message_json(message: MessageType, topic: &str, cdr: &[u8]) -> codewheel::Result<String> {
    let mut r = CdrReader::new(cdr)?;
    let number = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
    let value = match message.name {
        n if n == STRING.name => return r.string(),
        n if n == JOINT_STATE.name => {
            let (stamp, frame_id) = r.header()?;
            let name = r.string_seq()?;
            let position: Vec<_> = r.f64_seq()?.into_iter().map(number).collect();
            let velocity: Vec<_> = r.f64_seq()?.into_iter().map(number).collect();
            serde_json::json!({"stamp": stamp_json(stamp), "frame_id": frame_id, "name": name, "position": position, "velocity": velocity})
        }
        n if n == POSE_STAMPED.name => {
            let (stamp, frame_id) = r.header()?;
            let (p, q) = (r.f64s::<3>()?, r.f64s::<4>()?);
            serde_json::json!({"topic": topic, "stamp": stamp_json(stamp), "frame_id": frame_id, "position": p, "orientation": q})
        }
        n if n == TF_MESSAGE.name => {
            let transforms: Vec<_> = r
                .tf_message()?
                .into_iter()
                .map(|(stamp, frame_id, t)| {
                    serde_json::json!({"stamp": stamp_json(stamp), "frame_id": frame_id, "child_frame_id": t.child_frame_id,
                        "translation": t.translation, "rotation": t.rotation})
                })
                .collect();
            serde_json::json!({"transforms": transforms})
        }
        _ => {
            let (stamp, frame_id) = r.header()?;
            let format = r.string()?;
            serde_json::json!({"stamp": stamp_json(stamp), "frame_id": frame_id, "format": format, "bytes": r.bytes()?.len()})
        }
    };
    Ok(value.to_string())
}

/// Runs `codewheel echo`.
pub fn echo(a: EchoArgs) -> Result<()> {
    let namespace = names::validate_namespace(&a.zenoh.namespace).context("--ros2-namespace")?;
    let Some(message) = topic_type(&a.topic, &namespace) else {
        bail!(
            "{}: not one of codewheel's topics (/codewheel/readings, /codewheel/joint_states, /codewheel/tags/<robot>, /codewheel/world/<robot>, /tf, /codewheel/image_annotated)",
            a.topic
        );
    };
    let deadline = a.timeout.map(|t| Instant::now() + Duration::from_secs_f64(t));
    if a.count == Some(0) {
        bail!("--count 0 would print nothing");
    }
    let domain = codewheel::ros2::domain_from_env()?;
    let zenoh = a.zenoh.zenoh(true)?;
    let node = Node::open(&zenoh, domain, &namespace, "codewheel_echo").with_context(|| {
        format!("no Zenoh router at {} (start one: `ros2 run rmw_zenoh_cpp rmw_zenohd`, or zenohd)", zenoh.connect_text())
    })?;
    let subscription = node.subscribe(&a.topic, message, STATE_QOS, 64)?;
    eprintln!("echo: {} ({}) on domain {domain} over Zenoh ({})", subscription.topic(), message.name, zenoh.connect_text());
    codewheel::interrupt::install().context("cannot install the SIGINT and SIGTERM handlers")?;
    let mut printed = 0u64;
    let mut bad_said = false;
    while codewheel::interrupt::requested().is_none() {
        let wait = match deadline {
            Some(d) => match d.checked_duration_since(Instant::now()) {
                Some(left) => left.min(Duration::from_millis(200)),
                None => break,
            },
            None => Duration::from_millis(200),
        };
        let Some(m) = subscription.recv_timeout(wait)? else { continue };
        // The topic of a pattern's message is in its key: domain, topic, type, hash.
        let parts: Vec<&str> = m.key.split('/').collect();
        let topic = format!("/{}", parts.get(1..parts.len().saturating_sub(2)).unwrap_or_default().join("/"));
        match message_json(message, &topic, &m.payload) {
            Ok(line) => {
                outln!("{line}");
                printed += 1;
            }
            Err(e) if !bad_said => {
                eprintln!("warning: {topic}: a message that does not read as {}: {e}", message.name);
                bad_said = true;
            }
            Err(_) => {}
        }
        if a.count.is_some_and(|c| printed >= c) {
            break;
        }
    }
    node.close();
    eprintln!("echo: {printed} messages");
    match codewheel::interrupt::requested() {
        Some(sig) => Err(super::Interrupted(sig).into()),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codewheels_topics_have_their_types() {
        assert_eq!(topic_type("/codewheel/joint_states", "/").map(|t| t.name), Some(JOINT_STATE.name));
        assert_eq!(topic_type("codewheel/readings", "/lab").map(|t| t.name), Some(STRING.name));
        assert_eq!(topic_type("/lab/codewheel/tags/m3_1", "/lab").map(|t| t.name), Some(POSE_STAMPED.name));
        assert_eq!(topic_type("/codewheel/tags/*", "/").map(|t| t.name), Some(POSE_STAMPED.name));
        assert_eq!(topic_type("/codewheel/world/m3_1", "/").map(|t| t.name), Some(POSE_STAMPED.name));
        assert_eq!(topic_type("/tf", "/lab").map(|t| t.name), Some(TF_MESSAGE.name));
        assert!(topic_type("/chatter", "/").is_none());
        assert!(topic_type("/codewheel/tags/", "/").is_none());
    }
}
