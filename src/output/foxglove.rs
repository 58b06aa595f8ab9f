//! Live viewing in Foxglove: the topics of the MCAP recording
//! ([`super::mcap`]: JointState, a PoseStamped per robot, the annotated
//! image as CompressedImage, the readings as JSON) served as frames are read,
//! over the Foxglove WebSocket protocol, by the Foxglove SDK's server.
//!
//! - Channels: the ROS 2 messages as raw CDR with their `ros2msg` schema
//!   texts ([`crate::ros2::msg`], as in the MCAP file), the readings as `json` with
//!   their JSON Schema. Every channel, a tag channel per robot of the rig
//!   included, exists before the server starts, so a client is told of all
//!   of them when it connects.
//! - Cost with nobody watching: a message is built only for a channel some
//!   client subscribes to; the annotated image (drawn and JPEG-encoded) only
//!   when a client subscribes to the image channel. Unwrapping the joints is
//!   all that runs every frame.
//! - A slow client: each client's messages wait in a bounded queue of
//!   [`MESSAGE_BACKLOG`] messages; when it is full the oldest is dropped. The
//!   reading loop never waits for a client.
//! - The end: [`Sink::finish`] gives the connected clients up to [`DRAIN`]
//!   to take what is queued for them (it ends as soon as they have left),
//!   then stops the server and closes every connection.
//!
//! The protocol's subprotocol is `foxglove.sdk.v1` (the SDK's name for
//! `foxglove.websocket.v1`, the same protocol): the Foxglove app and recent
//! Lichtblick offer it; clients that offer only the old name are refused at
//! the handshake.

use super::topics::{self, FrameMessages};
use super::{Sink, SinkFrame};
use crate::error::{Error, Result};
use crate::output::mcap::{IMAGE, JOINT_STATES, READINGS, READINGS_SCHEMA};
use crate::readings::FrameReadings;
use crate::ros2::msg as ros;
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};
use std::collections::BTreeMap;
use std::net::{SocketAddr, ToSocketAddrs};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Messages queued per client before the oldest is dropped: 256 is over
/// 60 frames of one robot's four topics (two seconds at 30 fps), and at most
/// some 256 JPEG frames of memory per client.
pub const MESSAGE_BACKLOG: usize = 256;

/// How long [`FoxgloveServer::wait_for_client`] waits, after a client's first
/// subscription, for the rest of its subscriptions (a client subscribes to
/// each channel in a message of its own, all at once when it is told of them).
pub const SETTLE: Duration = Duration::from_millis(500);

/// The longest the end of a run waits for connected clients to take their
/// queued messages and leave.
pub const DRAIN: Duration = Duration::from_secs(5);

/// What the server's listener saw: subscriptions and clients.
#[derive(Default)]
struct Seen {
    subscriptions: u64,
    last_subscription: Option<Instant>,
    clients_connected: u64,
}

/// Counts subscriptions and clients for the waits of the run's start and end.
#[derive(Default)]
struct Watch {
    seen: Mutex<Seen>,
    changed: Condvar,
}

impl Watch {
    fn update(&self, f: impl FnOnce(&mut Seen)) {
        if let Ok(mut seen) = self.seen.lock() {
            f(&mut seen);
        }
        self.changed.notify_all();
    }
}

impl ServerListener for Watch {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        self.update(|s| {
            s.subscriptions += 1;
            s.last_subscription = Some(Instant::now());
        });
    }

    fn on_client_connect(&self) {
        self.update(|s| s.clients_connected += 1);
    }

    fn on_client_disconnect(&self) {
        self.update(|_| {});
    }
}

/// A live Foxglove WebSocket server of the readings.
pub struct FoxgloveServer {
    url: String,
    context: Arc<Context>,
    handle: Option<WebSocketServerHandle>,
    watch: Arc<Watch>,
    joints: Arc<RawChannel>,
    tags: BTreeMap<String, Arc<RawChannel>>,
    image: Arc<RawChannel>,
    readings: Arc<RawChannel>,
    messages: FrameMessages,
    frame_id: String,
}

/// A `ros2msg` schema.
fn ros2msg(name: &str, text: String) -> Schema {
    Schema::new(name, "ros2msg", text.into_bytes())
}

impl FoxgloveServer {
    /// Starts a server on `addr` (`HOST:PORT`; port 0 takes a free port, see
    /// [`FoxgloveServer::url`]) with a tag channel for each of `robots`.
    ///
    /// # Errors
    /// When the address does not resolve or cannot be bound (in use, not
    /// this machine's).
    pub fn start(addr: &str, robots: &[&str]) -> Result<Self> {
        let bad = |reason: String| Error::Foxglove { addr: addr.into(), reason };
        let target: SocketAddr = addr
            .to_socket_addrs()
            .map_err(|e| bad(format!("not a HOST:PORT address ({e})")))?
            .next()
            .ok_or_else(|| bad("the host has no address".into()))?;
        let context = Context::new();
        let channel = |topic: &str, encoding: &str, schema: Schema| {
            context
                .channel_builder(topic)
                .message_encoding(encoding)
                .schema(schema)
                .build_raw()
                .map_err(|e| bad(format!("channel {topic}: {e}")))
        };
        let joints = channel(JOINT_STATES, "cdr", ros2msg("sensor_msgs/msg/JointState", ros::joint_state_schema()))?;
        let mut tags = BTreeMap::new();
        for &r in robots {
            let c = channel(&topics::tag_topic(r), "cdr", ros2msg("geometry_msgs/msg/PoseStamped", ros::pose_stamped_schema()))?;
            tags.insert(r.to_string(), c);
        }
        let image = channel(IMAGE, "cdr", ros2msg("sensor_msgs/msg/CompressedImage", ros::compressed_image_schema()))?;
        let readings = channel(READINGS, "json", Schema::new("codewheel/FrameReadings", "jsonschema", READINGS_SCHEMA.as_bytes()))?;
        let watch = Arc::new(Watch::default());
        let host = match target {
            SocketAddr::V4(a) => a.ip().to_string(),
            SocketAddr::V6(a) => format!("[{}]", a.ip()),
        };
        let handle = context
            .websocket_server()
            .name("codewheel")
            .bind(host, target.port())
            .message_backlog_size(MESSAGE_BACKLOG)
            .listener(watch.clone())
            .start_blocking()
            .map_err(|e| bad(e.to_string()))?;
        let url = match target {
            SocketAddr::V4(a) => format!("ws://{}:{}", a.ip(), handle.port()),
            SocketAddr::V6(a) => format!("ws://[{}]:{}", a.ip(), handle.port()),
        };
        Ok(FoxgloveServer {
            url,
            context,
            handle: Some(handle),
            watch,
            joints,
            tags,
            image,
            readings,
            messages: FrameMessages::new(),
            frame_id: topics::CAMERA_FRAME.to_string(),
        })
    }

    /// Stamps the messages at `timebase`'s wall-clock times, as the MCAP
    /// recording of the same run ([`super::mcap::McapRecorder::with_timebase`]).
    pub fn with_timebase(mut self, timebase: crate::source::clock::Timebase) -> Self {
        self.messages.set_timebase(timebase);
        self
    }

    /// Names the frame the tag poses are in (the camera's; `world` for a fused stream).
    pub fn with_frame_id(mut self, frame_id: &str) -> Self {
        self.frame_id = frame_id.to_string();
        self
    }

    /// Serves one readings line and, when given, its annotated frame: what
    /// [`Sink::write`] does, for a caller with no pipeline (`fuse`).
    ///
    /// # Errors
    /// When a channel cannot be made, or the image or line cannot be encoded.
    pub fn publish(&mut self, readings: &FrameReadings, annotated: Option<&opencv::core::Mat>) -> Result<()> {
        let (stamp, time) = self.messages.times(readings);
        let meta = || PartialMetadata { log_time: Some(time) };
        if let Some(msg) = self.messages.joint_state(readings, stamp) {
            self.joints.log_with_meta(&msg, meta());
        }
        for r in &readings.robots {
            let c = self.channel_for(&r.name)?;
            if c.has_sinks() {
                c.log_with_meta(&topics::tag_pose_in(r, stamp, &self.frame_id), meta());
            }
        }
        if let (true, Some(a)) = (self.image.has_sinks(), annotated) {
            self.image.log_with_meta(&topics::image(&topics::jpeg(a)?, stamp), meta());
        }
        if self.readings.has_sinks() {
            let line = serde_json::to_vec(readings)
                .map_err(|e| Error::Foxglove { addr: self.url.clone(), reason: format!("readings line: {e}") })?;
            self.readings.log_with_meta(&line, meta());
        }
        Ok(())
    }

    /// The address clients connect to, `ws://HOST:PORT` (the port taken
    /// when port 0 was asked for).
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Blocks until a client has subscribed to a channel, and then until
    /// [`SETTLE`] has passed without a further subscription: the run starts
    /// with the client watching everything it asked for.
    pub fn wait_for_client(&self) {
        let Ok(mut seen) = self.watch.seen.lock() else { return };
        loop {
            let wait = match seen.last_subscription {
                None => Duration::from_secs(1),
                Some(t) => match SETTLE.checked_sub(t.elapsed()) {
                    Some(left) if !left.is_zero() => left,
                    _ => return,
                },
            };
            seen = match self.watch.changed.wait_timeout(seen, wait) {
                Ok((s, _)) => s,
                Err(_) => return,
            };
        }
    }

    fn client_count(&self) -> usize {
        self.handle.as_ref().map_or(0, WebSocketServerHandle::client_count)
    }

    /// Stops the server: waits up to [`DRAIN`] for the connected clients to
    /// leave, then closes every connection. Returns how many clients came.
    fn stop(&mut self) -> u64 {
        let deadline = Instant::now() + DRAIN;
        if let Ok(mut seen) = self.watch.seen.lock() {
            while self.client_count() > 0 {
                let Some(left) = deadline.checked_duration_since(Instant::now()).filter(|d| !d.is_zero()) else { break };
                // Woken by a disconnect; the count is looked at again at least every 100 ms.
                seen = match self.watch.changed.wait_timeout(seen, left.min(Duration::from_millis(100))) {
                    Ok((s, _)) => s,
                    Err(_) => break,
                };
            }
        }
        if let Some(handle) = self.handle.take() {
            handle.stop().wait_blocking();
        }
        self.watch.seen.lock().map_or(0, |s| s.clients_connected)
    }

    fn channel_for(&mut self, robot: &str) -> Result<Arc<RawChannel>> {
        if let Some(c) = self.tags.get(robot) {
            return Ok(c.clone());
        }
        // A robot the rig did not name when the server started.
        let topic = topics::tag_topic(robot);
        let c = self
            .context
            .channel_builder(topic.as_str())
            .message_encoding("cdr")
            .schema(ros2msg("geometry_msgs/msg/PoseStamped", ros::pose_stamped_schema()))
            .build_raw()
            .map_err(|e| Error::Foxglove { addr: self.url.clone(), reason: format!("channel {topic}: {e}") })?;
        self.tags.insert(robot.to_string(), c.clone());
        Ok(c)
    }
}

impl Sink for FoxgloveServer {
    /// A client watching the images gets the frame drawn from its windows.
    fn wants_windows(&self) -> bool {
        true
    }

    fn write(&mut self, frame: &SinkFrame<'_>, _warn: &mut dyn FnMut(&str)) -> Result<()> {
        // The frame is drawn here only when a client watches the images and no other sink drew it.
        let drawn;
        let annotated = match (frame.annotated, frame.image) {
            (Some(a), _) => Some(a),
            (None, Some(img)) if self.image.has_sinks() => {
                drawn = super::annotate::draw(img, frame.readings, frame.camera, frame.rig, frame.windows)?;
                Some(&drawn)
            }
            _ => None,
        };
        self.publish(frame.readings, annotated)
    }

    fn finish(&mut self) -> Result<Option<String>> {
        if self.handle.is_none() {
            return Ok(None);
        }
        let clients = self.stop();
        Ok(Some(format!("Foxglove server {} closed ({clients} client{} connected)", self.url, if clients == 1 { "" } else { "s" })))
    }
}

impl Drop for FoxgloveServer {
    fn drop(&mut self) {
        if let Some(handle) = self.handle.take() {
            // Not finished (the run failed before its end): close at once.
            drop(handle.stop());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_address_names_itself() {
        let e = FoxgloveServer::start("no-port-here", &["r"]).err().expect("refused");
        assert!(e.to_string().contains("no-port-here") && e.to_string().contains("HOST:PORT"), "{e}");
    }

    #[test]
    fn a_port_in_use_is_refused_with_its_address() {
        let first = FoxgloveServer::start("127.0.0.1:0", &["r"]).expect("a free port");
        let taken = first.url().trim_start_matches("ws://").to_string();
        let e = FoxgloveServer::start(&taken, &["r"]).err().expect("the port is taken");
        assert!(e.to_string().contains(&taken), "{e}");
    }
}
