//! Each frame's readings line as one UDP datagram, for a listener on the
//! robot or a dashboard. A datagram nobody listens to is not an error; a
//! failed send is said once.

use super::{Sink, SinkFrame};
use crate::error::{Error, Result};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

/// Sends readings lines to one address.
pub struct UdpSender {
    socket: UdpSocket,
    target: SocketAddr,
    warned: bool,
}

impl UdpSender {
    /// A socket for datagrams to `addr` (`HOST:PORT`), bound on the same address family.
    ///
    /// # Errors
    /// When the address does not resolve or no socket can be opened.
    pub fn new(addr: &str) -> Result<Self> {
        let bad = |reason: String| Error::InvalidParameter(format!("UDP {addr:?}: {reason}"));
        let target = addr
            .to_socket_addrs()
            .map_err(|e| bad(format!("not a HOST:PORT address ({e})")))?
            .next()
            .ok_or_else(|| bad("the host has no address".into()))?;
        if target.port() == 0 {
            return Err(bad("port 0 is no destination: give the port the receiver listens on".into()));
        }
        let local = if target.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" };
        let socket = UdpSocket::bind(local).map_err(|e| bad(format!("cannot open a UDP socket ({e})")))?;
        Ok(UdpSender { socket, target, warned: false })
    }
}

impl Sink for UdpSender {
    fn write(&mut self, frame: &SinkFrame<'_>, warn: &mut dyn FnMut(&str)) -> Result<()> {
        let line = serde_json::to_string(frame.readings).map_err(|e| Error::InvalidParameter(format!("readings line: {e}")))?;
        if let Err(e) = self.socket.send_to(line.as_bytes(), self.target) {
            if !self.warned {
                warn(&format!("UDP send to {} failed: {e}", self.target));
                self.warned = true;
            }
        }
        Ok(())
    }
}
