//! `read --ros2`: each frame's messages published live as a ROS 2 node
//! over rmw_zenoh ([`crate::ros2`]), built by the same code as the MCAP
//! recording's ([`super::topics`]):
//! - `/codewheel/joint_states` (`sensor_msgs/msg/JointState`), reliable, keep last 10;
//! - `/codewheel/tags/<robot>` (`geometry_msgs/msg/PoseStamped`, in the camera frame), reliable, keep last 10;
//! - `/tf` (`tf2_msgs/msg/TFMessage`, camera to each robot seen), reliable, keep last 100 (tf2's broadcaster);
//! - `/codewheel/world/<robot>` (`geometry_msgs/msg/PoseStamped`, in `world`;
//!   with `--camera-pose`, and from `fuse`), reliable, keep last 10;
//! - `/codewheel/readings` (`std_msgs/msg/String`, the readings line), reliable, keep last 10;
//! - `/codewheel/image_annotated` (`sensor_msgs/msg/CompressedImage`, JPEG,
//!   with `--annotate`), best effort, keep last 5 (ROS 2's sensor-data profile).
//!
//! The topics but `/tf` are relative to the node's namespace. The messages
//! are built on the reading thread and handed to a publishing thread of
//! their own through a queue of [`QUEUE`] frames; when the queue is full
//! (Zenoh or the network cannot keep up) a frame's messages are dropped and
//! counted, and the reading never waits. A router that is not there is said
//! once; Zenoh keeps trying, and publishing starts when it appears.

use super::topics::{self, FrameMessages};
use super::{Sink, SinkFrame};
use crate::error::Result;
use crate::readings::FrameReadings;
use crate::ros2::names::Qos;
use crate::ros2::node::{Node, Publisher, ZenohOptions};
use crate::ros2::{MessageType, COMPRESSED_IMAGE, JOINT_STATE, POSE_STAMPED, STRING, TF_MESSAGE};
use crate::source::clock::Timebase;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Frames waiting for the publishing thread, at most.
pub const QUEUE: usize = 64;
/// How often the publishing thread asks whether the session has a router or peer.
const CHECK_EVERY: Duration = Duration::from_millis(200);
/// How long after the start a session with no router or peer is said to have none.
const ROUTER_GRACE: Duration = Duration::from_secs(2);

/// Topic of the joint states (relative to the namespace).
pub const JOINT_STATES: &str = "codewheel/joint_states";
pub use super::topics::{TAGS, WORLD};
/// Topic of the readings lines.
pub const READINGS: &str = "codewheel/readings";
/// Topic of the annotated images.
pub const IMAGE: &str = "codewheel/image_annotated";
/// The transforms' topic (absolute, as tf2's).
pub const TF: &str = "/tf";

/// QoS of the state topics.
pub const STATE_QOS: Qos = Qos::reliable(10);
/// QoS of `/tf` (tf2_ros's `DynamicBroadcasterQoS`: keep last 100).
pub const TF_QOS: Qos = Qos::reliable(100);
/// QoS of the images (ROS 2's sensor-data profile).
pub const IMAGE_QOS: Qos = Qos::best_effort(5);

/// `read --ros2`'s settings.
#[derive(Clone, Debug)]
pub struct Ros2Options {
    /// How to reach the router or the other nodes.
    pub zenoh: ZenohOptions,
    /// `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The node's namespace.
    pub namespace: String,
    /// The node's name.
    pub node: String,
    /// The camera frame of the poses, transforms and images.
    pub frame_id: String,
    /// Whether to publish annotated images.
    pub images: bool,
    /// Wait for a subscriber of the readings before the first frame (a
    /// recorded clip published to `fuse`), at most this long.
    pub wait_for_subscriber: Option<Duration>,
    /// One camera of several: its name (the transforms' children are
    /// `NAME/ROBOT`) and, when located, its pose in the world (`/tf` from
    /// `world` to the camera frame, and the robots' world poses).
    pub placement: Option<crate::world::CameraPlace>,
}

/// A robot name as a topic name's last part: what is not a letter, digit
/// or `_` becomes `_`, and a leading digit gets a `_` before it
/// (`m3-1` is `m3_1`).
pub fn topic_part(robot: &str) -> String {
    let mut s: String = robot.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' { c } else { '_' }).collect();
    if s.is_empty() || s.starts_with(|c: char| c.is_ascii_digit()) {
        s.insert(0, '_');
    }
    s
}

/// One frame's messages for the publishing thread.
#[derive(Default)]
struct Outgoing {
    joint_state: Option<Vec<u8>>,
    tags: Vec<(String, Vec<u8>)>,
    world: Vec<(String, Vec<u8>)>,
    tf: Option<Vec<u8>>,
    readings: Vec<u8>,
    image: Option<Vec<u8>>,
}

/// What the publishing thread tells the reader.
#[derive(Debug, Default)]
struct Shared {
    sent: AtomicU64,
    failed: AtomicU64,
    notes: Mutex<Vec<String>>,
}

impl Shared {
    fn note(&self, text: String) {
        if let Ok(mut n) = self.notes.lock() {
            n.push(text);
        }
    }
}

/// The ROS 2 node of a `read` run.
pub struct Ros2Sink {
    queue: Option<SyncSender<Outgoing>>,
    thread: Option<JoinHandle<()>>,
    shared: Arc<Shared>,
    dropped: u64,
    messages: FrameMessages,
    options: Ros2Options,
    description: String,
}

impl Ros2Sink {
    /// Opens the node (its names and endpoints checked, its session
    /// opened) and starts the publishing thread; `robots` are the rig's,
    /// whose tag topics are declared at once.
    ///
    /// # Errors
    /// When a name or endpoint is bad, or the session cannot open.
    pub fn start(options: Ros2Options, robots: &[String]) -> Result<Self> {
        let node = Node::open(&options.zenoh, options.domain, &options.namespace, &options.node)?;
        let mut publishers = Publishers::declare(&node, options.images)?;
        for r in robots {
            publishers.tag(&node, r)?;
        }
        if let Some(limit) = options.wait_for_subscriber {
            let since = Instant::now();
            while !publishers.readings.has_subscribers() {
                if since.elapsed() >= limit || crate::interrupt::requested().is_some() {
                    return Err(crate::Error::Zenoh {
                        what: "waiting for a subscriber".into(),
                        reason: format!("none of {} came in {:.0} s", publishers.readings.topic(), limit.as_secs_f64()),
                    });
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            // The subscriber's interest in every topic arrives together; give it a moment to settle.
            std::thread::sleep(Duration::from_millis(100));
        }
        let description = format!(
            "ROS 2 node {}{} on domain {} over Zenoh ({})",
            if node.namespace() == "/" { "/".to_string() } else { format!("{}/", node.namespace()) },
            options.node,
            options.domain,
            options.zenoh.connect_text()
        );
        let shared = Arc::new(Shared::default());
        let (queue, rx) = std::sync::mpsc::sync_channel(QUEUE);
        let thread = {
            let shared = shared.clone();
            let connect = options.zenoh.connect_text();
            std::thread::Builder::new()
                .name("codewheel-ros2".into())
                .spawn(move || publish_loop(node, publishers, rx, &shared, &connect))
                .map_err(|e| crate::Error::Zenoh { what: "publishing thread".into(), reason: e.to_string() })?
        };
        Ok(Ros2Sink { queue: Some(queue), thread: Some(thread), shared, dropped: 0, messages: FrameMessages::new(), options, description })
    }

    /// Stamps messages at `timebase`'s wall-clock times.
    pub fn set_timebase(&mut self, timebase: Timebase) {
        self.messages.set_timebase(timebase);
    }

    /// What the node is, as said to a user.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// Publishes one readings line (and its annotated frame, with images):
    /// what [`Sink::write`] does, for a caller with no pipeline (`fuse`).
    ///
    /// # Errors
    /// When the line cannot be written as JSON, the image cannot be
    /// encoded, or the publishing thread stopped.
    pub fn publish(&mut self, readings: &FrameReadings, annotated: Option<&opencv::core::Mat>, warn: &mut dyn FnMut(&str)) -> Result<()> {
        if let Ok(mut notes) = self.shared.notes.lock() {
            for n in notes.drain(..) {
                warn(&n);
            }
        }
        let frame_id = self.options.frame_id.as_str();
        let (stamp, _) = self.messages.times(readings);
        let line =
            serde_json::to_string(readings).map_err(|e| crate::Error::Zenoh { what: "readings line".into(), reason: e.to_string() })?;
        let image = match (self.options.images, annotated) {
            (true, Some(a)) => Some(topics::image_in(&topics::jpeg(a)?, stamp, frame_id)),
            _ => None,
        };
        let out = Outgoing {
            // Unwrapped here, in frame order, whether or not the frame is sent.
            joint_state: self.messages.joint_state(readings, stamp),
            tags: readings.robots.iter().map(|r| (r.name.clone(), topics::tag_pose_in(r, stamp, frame_id))).collect(),
            tf: match &self.options.placement {
                Some(p) => topics::tf_placed(readings, stamp, frame_id, &p.name, p.world_from_camera.as_ref()),
                None => topics::tf(readings, stamp, frame_id),
            },
            world: readings.robots.iter().filter_map(|r| topics::world_pose(r, stamp).map(|m| (r.name.clone(), m))).collect(),
            readings: crate::ros2::msg::string_message(&line),
            image,
        };
        if let Some(q) = &self.queue {
            match q.try_send(out) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => self.dropped += 1,
                Err(TrySendError::Disconnected(_)) => {
                    return Err(crate::Error::Zenoh { what: "publishing thread".into(), reason: "it stopped".into() })
                }
            }
        }
        Ok(())
    }

    fn stop(&mut self) {
        drop(self.queue.take());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The publishers of a node, the tag poses' one per robot.
struct Publishers {
    joint_states: Publisher,
    tf: Publisher,
    readings: Publisher,
    image: Option<Publisher>,
    tags: BTreeMap<String, Publisher>,
    world: BTreeMap<String, Publisher>,
}

impl Publishers {
    fn declare(node: &Node, images: bool) -> Result<Self> {
        let p = |topic: &str, m: MessageType, q: Qos| node.publisher(topic, m, q);
        Ok(Publishers {
            joint_states: p(JOINT_STATES, JOINT_STATE, STATE_QOS)?,
            tf: p(TF, TF_MESSAGE, TF_QOS)?,
            readings: p(READINGS, STRING, STATE_QOS)?,
            image: images.then(|| p(IMAGE, COMPRESSED_IMAGE, IMAGE_QOS)).transpose()?,
            tags: BTreeMap::new(),
            world: BTreeMap::new(),
        })
    }

    fn tag(&mut self, node: &Node, robot: &str) -> Result<&mut Publisher> {
        pose_publisher(&mut self.tags, node, TAGS, robot)
    }

    fn world(&mut self, node: &Node, robot: &str) -> Result<&mut Publisher> {
        pose_publisher(&mut self.world, node, WORLD, robot)
    }
}

/// `robot`'s pose publisher under `prefix` (`TAGS`, `WORLD`), declared the first time it is asked for.
fn pose_publisher<'a>(map: &'a mut BTreeMap<String, Publisher>, node: &Node, prefix: &str, robot: &str) -> Result<&'a mut Publisher> {
    match map.entry(robot.to_string()) {
        std::collections::btree_map::Entry::Occupied(e) => Ok(e.into_mut()),
        std::collections::btree_map::Entry::Vacant(e) => {
            Ok(e.insert(node.publisher(&format!("{prefix}/{}", topic_part(robot)), POSE_STAMPED, STATE_QOS)?))
        }
    }
}

fn publish_loop(node: Node, mut p: Publishers, rx: Receiver<Outgoing>, shared: &Shared, connect: &str) {
    let started = Instant::now();
    let (mut said_absent, mut was_connected) = (false, false);
    let mut failures_said = false;
    // The session's links are asked after at most every CHECK_EVERY, not on every frame.
    let mut checked: Option<Instant> = None;
    loop {
        let next = rx.recv_timeout(CHECK_EVERY);
        if checked.is_none_or(|t| t.elapsed() >= CHECK_EVERY) {
            checked = Some(Instant::now());
            let connected = node.connections() > 0;
            if connected && !was_connected && said_absent {
                shared.note(format!("ROS 2: connected to Zenoh at {connect}; publishing"));
            }
            if !connected && !said_absent && started.elapsed() >= ROUTER_GRACE {
                shared.note(format!(
                    "ROS 2: no Zenoh router or node answers at {connect} (start one: `ros2 run rmw_zenoh_cpp rmw_zenohd`, or zenohd); reading goes on and the topics are published once it is there"
                ));
                said_absent = true;
            }
            if was_connected && !connected {
                shared
                    .note(format!("ROS 2: the Zenoh connection to {connect} is lost; reading goes on, publishing resumes when it is back"));
                said_absent = true;
            }
            was_connected = connected;
        }
        match next {
            Ok(out) => publish_frame(&node, &mut p, out, shared, &mut failures_said),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    drop(p);
    node.close();
}

/// Publishes one frame's messages; the first failure is said.
fn publish_frame(node: &Node, p: &mut Publishers, out: Outgoing, shared: &Shared, failures_said: &mut bool) {
    let mut send = |publisher: &mut Publisher, msg: Vec<u8>| match publisher.publish(msg) {
        Ok(()) => {
            shared.sent.fetch_add(1, Ordering::Relaxed);
        }
        Err(e) => {
            shared.failed.fetch_add(1, Ordering::Relaxed);
            if !*failures_said {
                shared.note(format!("ROS 2: {e}"));
                *failures_said = true;
            }
        }
    };
    if let Some(m) = out.joint_state {
        send(&mut p.joint_states, m);
    }
    for (robot, m) in out.tags {
        match p.tag(node, &robot) {
            Ok(publisher) => send(publisher, m),
            Err(e) => shared.note(format!("ROS 2: robot {robot}: {e}")),
        }
    }
    for (robot, m) in out.world {
        match p.world(node, &robot) {
            Ok(publisher) => send(publisher, m),
            Err(e) => shared.note(format!("ROS 2: robot {robot}: {e}")),
        }
    }
    if let Some(m) = out.tf {
        send(&mut p.tf, m);
    }
    send(&mut p.readings, out.readings);
    if let (Some(m), Some(publisher)) = (out.image, p.image.as_mut()) {
        send(publisher, m);
    }
}

impl Sink for Ros2Sink {
    fn wants_annotation(&self) -> bool {
        self.options.images
    }

    fn write(&mut self, frame: &SinkFrame<'_>, warn: &mut dyn FnMut(&str)) -> Result<()> {
        self.publish(frame.readings, frame.annotated, warn)
    }

    fn finish(&mut self) -> Result<Option<String>> {
        self.stop();
        let sent = self.shared.sent.load(Ordering::Relaxed);
        let failed = self.shared.failed.load(Ordering::Relaxed);
        let mut text = format!("{}: {sent} messages published", self.description);
        if self.dropped > 0 {
            text += &format!(", {} frames dropped (the publishing queue was full)", self.dropped);
        }
        if failed > 0 {
            text += &format!(", {failed} messages Zenoh could not send");
        }
        Ok(Some(text))
    }
}

impl Drop for Ros2Sink {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_names_become_topic_parts() {
        assert_eq!(topic_part("m3-1"), "m3_1");
        assert_eq!(topic_part("3pi"), "_3pi");
        assert_eq!(topic_part("r_2"), "r_2");
        for r in ["m3-1", "3pi", "a b", ""] {
            assert!(crate::ros2::names::validate_topic(&format!("/codewheel/tags/{}", topic_part(r))).is_ok(), "{r}");
        }
    }
}
