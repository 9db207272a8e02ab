//! One connection, in a thread of its own: the WebSocket handshake (only with the
//! `foxglove.websocket.v1` subprotocol; anything else gets HTTP 400 naming it), `serverInfo` and
//! `advertise`, then a loop that reads the client's operations (5 ms read timeout) and writes
//! the frames of its subscriptions from its hub queue. Its WebSocket write buffer is bounded
//! (a frame that does not fit is dropped and counted), and a client that stops reading only
//! stalls its own thread: the receiving thread never waits for it.

use crate::hub::{ClientPort, Hub};
use crate::protocol::{self, ClientOp, Level, ROBOT_DESCRIPTION, SUBPROTOCOL};
use std::collections::HashMap;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tungstenite::http::{HeaderValue, StatusCode};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Error as WsError, Message, WebSocket};

/// What every connection shares.
pub(crate) struct Shared {
    pub hub: Arc<Hub>,
    /// The `serverInfo` message.
    pub server_info: String,
    /// The `advertise` message.
    pub advertise: String,
    /// Channel ids run `1..=channels`.
    pub channels: usize,
    /// The URDF (the `/robot_description` parameter).
    pub urdf: Option<String>,
    pub stop: Arc<AtomicBool>,
    /// Frames dropped at a full WebSocket write buffer, over all clients.
    pub ws_dropped: AtomicU64,
    /// Message-data frames written, over all clients.
    pub sent: AtomicU64,
}

/// Largest WebSocket write buffer of one client (bytes).
const MAX_WRITE_BUFFER: usize = 4 << 20;
/// Frames written per loop turn at most (then the client's messages are read again).
const FRAMES_PER_TURN: usize = 512;

fn offers_subprotocol(req: &Request) -> bool {
    req.headers()
        .get_all("sec-websocket-protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL)
}

fn is_timeout(e: &WsError) -> bool {
    matches!(e, WsError::Io(io) if matches!(io.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut))
}

/// Serves one accepted connection until it closes or the view stops.
pub(crate) fn serve(stream: TcpStream, peer: SocketAddr, shared: &Shared) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
    let check = |req: &Request, mut resp: Response| -> Result<Response, ErrorResponse> {
        if !offers_subprotocol(req) {
            let mut e = ErrorResponse::new(Some(format!(
                "touchplan-view speaks the {SUBPROTOCOL} subprotocol only (Foxglove: Open \
                 connection, Foxglove WebSocket)"
            )));
            *e.status_mut() = StatusCode::BAD_REQUEST;
            return Err(e);
        }
        resp.headers_mut().insert(
            "sec-websocket-protocol",
            HeaderValue::from_static(SUBPROTOCOL),
        );
        Ok(resp)
    };
    let config = WebSocketConfig::default().max_write_buffer_size(MAX_WRITE_BUFFER);
    let mut ws = match tungstenite::accept_hdr_with_config(stream, check, Some(config)) {
        Ok(ws) => ws,
        Err(e) => {
            tracing::warn!(%peer, "WebSocket handshake failed: {e}");
            return;
        }
    };
    let _ = ws
        .get_ref()
        .set_read_timeout(Some(Duration::from_millis(5)));
    tracing::info!(%peer, "client connected");
    let port = shared.hub.connect();
    let mut conn = Connection {
        shared,
        port: &port,
        subs: HashMap::new(),
        buf: Vec::with_capacity(4096),
    };
    let result = conn.run(&mut ws);
    shared.hub.disconnect(port.id());
    let dropped = port.dropped.load(Ordering::Relaxed);
    match result {
        Ok(()) => tracing::info!(%peer, queue_dropped = dropped, "client disconnected"),
        Err(e) => tracing::info!(%peer, queue_dropped = dropped, "client gone: {e}"),
    }
}

struct Connection<'a> {
    shared: &'a Shared,
    port: &'a ClientPort,
    /// Subscription id -> channel id.
    subs: HashMap<u32, u32>,
    buf: Vec<u8>,
}

impl Connection<'_> {
    fn run(&mut self, ws: &mut WebSocket<TcpStream>) -> Result<(), WsError> {
        ws.send(Message::text(self.shared.server_info.clone()))?;
        ws.send(Message::text(self.shared.advertise.clone()))?;
        loop {
            if self.shared.stop.load(Ordering::Acquire) {
                let _ = ws.close(None);
                let _ = ws.flush();
                return Ok(());
            }
            match ws.read() {
                Ok(Message::Text(t)) => self.handle(ws, t.as_str())?,
                Ok(Message::Binary(_)) => self.status(
                    ws,
                    Level::Warning,
                    "touchplan-view does not take client messages (no clientPublish)".into(),
                )?,
                Ok(_) => {}
                Err(e) if is_timeout(&e) => {}
                Err(WsError::ConnectionClosed | WsError::AlreadyClosed) => return Ok(()),
                Err(e) => return Err(e),
            }
            self.write_frames(ws)?;
            match ws.flush() {
                Ok(()) => {}
                Err(e) if is_timeout(&e) => {}
                Err(e) => return Err(e),
            }
        }
    }

    fn status(
        &mut self,
        ws: &mut WebSocket<TcpStream>,
        level: Level,
        msg: String,
    ) -> Result<(), WsError> {
        tracing::debug!("status to client: {msg}");
        self.write(ws, Message::text(protocol::status(level, &msg)))
    }

    /// Queues a message; a full write buffer drops it (counted).
    fn write(&mut self, ws: &mut WebSocket<TcpStream>, msg: Message) -> Result<(), WsError> {
        match ws.write(msg) {
            Ok(()) => Ok(()),
            Err(WsError::WriteBufferFull(_)) => {
                self.shared.ws_dropped.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(e) if is_timeout(&e) => Ok(()),
            Err(e) => Err(e),
        }
    }

    fn send_frame(
        &mut self,
        ws: &mut WebSocket<TcpStream>,
        sub: u32,
        frame: &crate::hub::Frame,
    ) -> Result<(), WsError> {
        protocol::message_data_into(&mut self.buf, sub, frame.time_ns, &frame.payload);
        let msg = Message::binary(self.buf.clone());
        self.shared.sent.fetch_add(1, Ordering::Relaxed);
        self.write(ws, msg)
    }

    fn write_frames(&mut self, ws: &mut WebSocket<TcpStream>) -> Result<(), WsError> {
        for _ in 0..FRAMES_PER_TURN {
            let Ok(frame) = self.port.rx.try_recv() else {
                return Ok(());
            };
            let subs: Vec<u32> = self
                .subs
                .iter()
                .filter(|(_, c)| **c == frame.channel)
                .map(|(s, _)| *s)
                .collect();
            for sub in subs {
                self.send_frame(ws, sub, &frame)?;
            }
        }
        Ok(())
    }

    fn handle(&mut self, ws: &mut WebSocket<TcpStream>, text: &str) -> Result<(), WsError> {
        let op = match protocol::parse_client(text) {
            Ok(op) => op,
            Err(e) => return self.status(ws, Level::Error, e.to_string()),
        };
        match op {
            ClientOp::Subscribe(list) => {
                for (sub, channel) in list {
                    if channel == 0 || channel as usize > self.shared.channels {
                        self.status(ws, Level::Error, format!("subscribe: no channel {channel}"))?;
                        continue;
                    }
                    self.subs.insert(sub, channel);
                    self.port.subscribed[channel as usize].store(true, Ordering::Relaxed);
                    // The newest message at once: latched topics (the URDF, the roster) and
                    // slow ones show without waiting for the next sample.
                    if let Some(f) = self.shared.hub.latest(channel) {
                        self.send_frame(ws, sub, &f)?;
                    }
                }
            }
            ClientOp::Unsubscribe(ids) => {
                for sub in ids {
                    if let Some(channel) = self.subs.remove(&sub)
                        && !self.subs.values().any(|c| *c == channel)
                    {
                        self.port.subscribed[channel as usize].store(false, Ordering::Relaxed);
                    }
                }
            }
            ClientOp::GetParameters { names, id } => {
                let mut params = Vec::new();
                if let Some(urdf) = &self.shared.urdf
                    && (names.is_empty() || names.iter().any(|n| n == ROBOT_DESCRIPTION))
                {
                    params.push((ROBOT_DESCRIPTION, serde_json::json!(urdf)));
                }
                let msg = protocol::parameter_values(&params, id.as_deref());
                self.write(ws, Message::text(msg))?;
            }
            ClientOp::Unsupported(op) => {
                self.status(
                    ws,
                    Level::Warning,
                    format!("touchplan-view does not offer {op:?}"),
                )?;
            }
        }
        Ok(())
    }
}
