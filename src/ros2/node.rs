//! The Zenoh session of a ROS 2 node, its publishers and subscriptions.
//!
//! The session is set up as rmw_zenoh sets up a node's
//! (`rmw_zenoh_cpp/config/DEFAULT_RMW_ZENOH_SESSION_CONFIG.json5`): a peer
//! that connects to a router (by default `tcp/localhost:7447`, where
//! `ros2 run rmw_zenoh_cpp rmw_zenohd` or any `zenohd` listens), listens on
//! a port of its own on the loopback address for the other nodes (the
//! router tells them where: gossip), and never scouts by multicast. With no
//! router there the session still opens and Zenoh keeps trying to connect,
//! so publishing starts when the router appears.

use super::attachment::Attachment;
use super::names::{self, EntityKind, NodeInfo, Qos, TopicInfo};
use super::MessageType;
use crate::error::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use zenoh::Wait;

/// Where rmw_zenoh's router listens by default.
pub const DEFAULT_ROUTER: &str = "tcp/localhost:7447";
/// What a node listens on by default: a free port of the loopback address.
pub const DEFAULT_LISTEN: &str = "tcp/localhost:0";

/// How to reach the other nodes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ZenohOptions {
    /// Endpoints to connect to (`tcp/HOST:PORT`); empty: [`DEFAULT_ROUTER`].
    pub connect: Vec<String>,
    /// Endpoints to listen on; empty: [`DEFAULT_LISTEN`].
    pub listen: Vec<String>,
    /// A client of the router rather than a peer: it listens on nothing,
    /// its router serves it every message (a peer takes other peers'
    /// messages from them directly, where rmw_zenoh's router brokers none),
    /// and opening fails when no router answers.
    pub client: bool,
}

fn zenoh_error(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Zenoh { what: what.to_string(), reason: e.to_string() }
}

/// Checks an endpoint: `tcp/HOST:PORT` (this build speaks TCP only).
///
/// # Errors
/// When it is not one.
pub fn validate_endpoint(endpoint: &str) -> Result<()> {
    let bad = |why: &str| Err(Error::InvalidParameter(format!("Zenoh endpoint {endpoint:?}: {why}")));
    let Some(address) = endpoint.strip_prefix("tcp/") else {
        return bad("give tcp/HOST:PORT (this build of codewheel speaks Zenoh over TCP only)");
    };
    let Some((host, port)) = address.rsplit_once(':') else { return bad("no :PORT") };
    if host.is_empty() || port.parse::<u16>().is_err() {
        return bad("HOST:PORT with a port of 0 to 65535");
    }
    Ok(())
}

impl ZenohOptions {
    /// Checks every endpoint given ([`validate_endpoint`]; the defaults are good).
    ///
    /// # Errors
    /// When one is not `tcp/HOST:PORT`.
    pub fn validate(&self) -> Result<()> {
        self.connect.iter().chain(&self.listen).try_for_each(|e| validate_endpoint(e))
    }

    /// The session's configuration.
    ///
    /// # Errors
    /// When an endpoint is not `tcp/HOST:PORT`.
    pub fn config(&self) -> Result<zenoh::Config> {
        self.validate()?;
        let list = |given: &[String], default: &str| -> Result<String> {
            let endpoints: Vec<&str> = if given.is_empty() { vec![default] } else { given.iter().map(String::as_str).collect() };
            serde_json::to_string(&endpoints).map_err(|e| zenoh_error("configuration", e))
        };
        let mut config = zenoh::Config::default();
        let mut settings = vec![
            ("mode", if self.client { "\"client\"" } else { "\"peer\"" }.to_string()),
            ("connect/endpoints", list(&self.connect, DEFAULT_ROUTER)?),
            ("scouting/multicast/enabled", "false".to_string()),
        ];
        if !self.client {
            settings.push(("listen/endpoints", list(&self.listen, DEFAULT_LISTEN)?));
        }
        for (key, value) in settings {
            config.insert_json5(key, &value).map_err(|e| zenoh_error(&format!("configuration {key}"), e))?;
        }
        Ok(config)
    }

    /// The endpoints connected to, as said to a user.
    pub fn connect_text(&self) -> String {
        if self.connect.is_empty() {
            DEFAULT_ROUTER.to_string()
        } else {
            self.connect.join(", ")
        }
    }
}

/// A ROS 2 node on a Zenoh session: announced while it lives.
pub struct Node {
    session: zenoh::Session,
    info: NodeInfo,
    next_id: AtomicU64,
    _token: zenoh::liveliness::LivelinessToken,
}

impl std::fmt::Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Node({}{}, domain {})", self.info.namespace.trim_end_matches('/'), self.info.name, self.info.domain)
    }
}

impl Node {
    /// Opens a session and announces the node `name` in `namespace` on `domain`.
    ///
    /// # Errors
    /// When a name is not ROS 2's, an endpoint is bad or cannot be listened
    /// on, or the session cannot open.
    pub fn open(options: &ZenohOptions, domain: u32, namespace: &str, name: &str) -> Result<Node> {
        names::validate_node_name(name)?;
        let namespace = names::validate_namespace(namespace)?;
        let session = zenoh::open(options.config()?).wait().map_err(|e| zenoh_error("opening the session", e))?;
        let info = NodeInfo { domain, zid: session.zid().to_string(), node_id: 0, namespace, name: name.to_string() };
        let key = names::liveliness_token(&info, 0, EntityKind::Node, None);
        let token = session.liveliness().declare_token(&key).wait().map_err(|e| zenoh_error(&key, e))?;
        Ok(Node { session, info, next_id: AtomicU64::new(1), _token: token })
    }

    /// The node's namespace (`/` or `/a/b`).
    pub fn namespace(&self) -> &str {
        &self.info.namespace
    }

    /// The routers and peers the session is connected to now.
    pub fn connections(&self) -> usize {
        let info = self.session.info();
        info.routers_zid().wait().count() + info.peers_zid().wait().count()
    }

    fn endpoint(
        &self,
        topic: &str,
        message: MessageType,
        qos: Qos,
        kind: EntityKind,
    ) -> Result<(String, String, [u8; 16], zenoh::liveliness::LivelinessToken)> {
        let topic = names::resolve_topic(&self.info.namespace, topic);
        names::validate_topic(&topic)?;
        let hash = message.hash();
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        let t = TopicInfo { topic: &topic, type_name: message.name, type_hash: &hash, qos };
        let token_key = names::liveliness_token(&self.info, id, kind, Some(&t));
        let token = self.session.liveliness().declare_token(&token_key).wait().map_err(|e| zenoh_error(&token_key, e))?;
        Ok((names::topic_key(self.info.domain, &topic, message.name, &hash), topic, names::gid(&token_key), token))
    }

    /// A publisher of `message` on `topic` (relative to the namespace, or
    /// absolute), announced with `qos`.
    ///
    /// # Errors
    /// When the topic is not a ROS 2 name, or Zenoh refuses the publisher.
    pub fn publisher(&self, topic: &str, message: MessageType, qos: Qos) -> Result<Publisher> {
        let (key, topic, gid, token) = self.endpoint(topic, message, qos, EntityKind::Publisher)?;
        let reliability = if qos.reliable { zenoh::qos::Reliability::Reliable } else { zenoh::qos::Reliability::BestEffort };
        // A slow subscriber or link drops messages rather than holding the reader.
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .reliability(reliability)
            .wait()
            .map_err(|e| zenoh_error(&key, e))?;
        Ok(Publisher { publisher, topic, gid, sequence_number: 0, _token: token })
    }

    /// A subscription to `message` on `topic`; `topic` may hold `*` for a
    /// whole part (`codewheel/tags/*`). Messages wait in a queue of
    /// `capacity`, the oldest dropped when it is full.
    ///
    /// # Errors
    /// When the topic is not a ROS 2 name, or Zenoh refuses the subscription.
    pub fn subscribe(&self, topic: &str, message: MessageType, qos: Qos, capacity: usize) -> Result<Subscription> {
        let pattern = topic.contains('*');
        // A pattern is announced by no token (no one topic to announce).
        let (key, topic, token) = if pattern {
            let topic = names::resolve_topic(&self.info.namespace, topic);
            let key = names::topic_key(self.info.domain, &topic, message.name, &message.hash());
            (key, topic, None)
        } else {
            let (key, topic, _, token) = self.endpoint(topic, message, qos, EntityKind::Subscription)?;
            (key, topic, Some(token))
        };
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .with(zenoh::handlers::RingChannel::new(capacity.max(1)))
            .wait()
            .map_err(|e| zenoh_error(&key, e))?;
        Ok(Subscription { subscriber, topic, _token: token })
    }

    /// Ends the session (its tokens leave with it).
    pub fn close(self) {
        drop(self._token);
        let _ = self.session.close().wait();
    }
}

/// One topic's publisher.
pub struct Publisher {
    publisher: zenoh::pubsub::Publisher<'static>,
    topic: String,
    gid: [u8; 16],
    sequence_number: i64,
    _token: zenoh::liveliness::LivelinessToken,
}

impl Publisher {
    /// The topic (fully qualified).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The publisher's gid (as its messages' attachments carry it).
    pub fn gid(&self) -> [u8; 16] {
        self.gid
    }

    /// Whether a subscriber anywhere in the session's reach matches the topic now.
    pub fn has_subscribers(&self) -> bool {
        self.publisher.matching_status().wait().is_ok_and(|m| m.matching())
    }

    /// Publishes one CDR message with its attachment.
    ///
    /// # Errors
    /// When Zenoh cannot send it.
    pub fn publish(&mut self, cdr: Vec<u8>) -> Result<()> {
        self.sequence_number += 1;
        let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
        let attachment = Attachment {
            sequence_number: self.sequence_number,
            source_timestamp_ns: i64::try_from(now.as_nanos()).unwrap_or(i64::MAX),
            gid: self.gid,
        };
        self.publisher.put(cdr).attachment(attachment.encode().to_vec()).wait().map_err(|e| zenoh_error(&self.topic, e))
    }
}

/// A message taken by a [`Subscription`].
#[derive(Clone, Debug)]
pub struct Message {
    /// The data key it came on.
    pub key: String,
    /// The CDR payload.
    pub payload: Vec<u8>,
    /// Its attachment, when it had a valid one.
    pub attachment: Option<Attachment>,
}

/// One topic's subscription.
pub struct Subscription {
    subscriber: zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
    topic: String,
    _token: Option<zenoh::liveliness::LivelinessToken>,
}

impl Subscription {
    /// The topic (fully qualified; a pattern as given).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The next message, waiting at most `timeout`.
    ///
    /// # Errors
    /// When the session has closed.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Message>> {
        let sample = self.subscriber.recv_timeout(timeout).map_err(|e| zenoh_error(&self.topic, e))?;
        Ok(sample.map(|s| Message {
            key: s.key_expr().as_str().to_string(),
            payload: s.payload().to_bytes().into_owned(),
            attachment: s.attachment().and_then(|a| Attachment::decode(&a.to_bytes()).ok()),
        }))
    }
}
