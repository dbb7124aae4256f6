//! The console's WebSocket (`GET /ws`): live status and events to the page, and the little the
//! page may say back.
//!
//! The server sends JSON text messages: first `{"type":"welcome","client":N}` (the number the
//! page names itself by in its requests), then every [`Push`](super::link::Push) (`status`,
//! `event`, `link`), and `{"type":"lagged","missed":n}` if this client fell behind.
//!
//! The page may send `{"type":"hello","name":…}` (answered with `welcome` again) and
//! `{"type":"ping"}` (answered `{"type":"pong"}`); nothing it sends over the WebSocket reaches
//! the daemon. Anything else closes the connection with a status code saying why:
//!
//! | received | close code |
//! |---|---|
//! | a frame that breaks the WebSocket protocol | 1002 (protocol error) |
//! | text that is not UTF-8, or not a JSON object | 1007 (invalid payload) |
//! | a binary message, an unknown `type`, a message over [`MAX_MESSAGE_BYTES`] | 1008 (policy) |

use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::Response as HttpResponse;
use serde::Deserialize;
use serde_json::json;
use tokio::sync::broadcast;

use super::server::{next_client, AppState};

/// Largest message the page may send, bytes.
pub const MAX_MESSAGE_BYTES: usize = 4096;

/// Close codes (RFC 6455 §7.4.1).
pub mod close_code {
    /// A frame broke the protocol.
    pub const PROTOCOL: u16 = 1002;
    /// The payload does not fit its type (not UTF-8, not JSON).
    pub const INVALID_PAYLOAD: u16 = 1007;
    /// The message breaks this endpoint's rules.
    pub const POLICY: u16 = 1008;
}

/// What the page may send.
#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum FromPage {
    /// Introduces the page (the name is informative).
    Hello {
        #[serde(default)]
        #[allow(dead_code)]
        name: Option<String>,
    },
    /// Asks for a pong.
    Ping,
}

/// `GET /ws`: upgrades, after the access check the router already made.
pub async fn upgrade(State(state): State<AppState>, ws: WebSocketUpgrade) -> HttpResponse {
    ws.max_message_size(MAX_MESSAGE_BYTES)
        .max_frame_size(MAX_MESSAGE_BYTES)
        .on_upgrade(move |socket| session(socket, state))
}

async fn send_json(socket: &mut WebSocket, value: &impl serde::Serialize) -> bool {
    match serde_json::to_string(value) {
        Ok(text) => socket.send(Message::Text(text.into())).await.is_ok(),
        Err(_) => true,
    }
}

async fn close(mut socket: WebSocket, code: u16, reason: &str) {
    let _ = socket
        .send(Message::Close(Some(CloseFrame {
            code,
            reason: reason.chars().take(120).collect::<String>().into(),
        })))
        .await;
}

/// How a received message is judged.
enum Judged {
    Reply(serde_json::Value),
    Close(u16, String),
    Ignore,
}

fn judge(message: Message, client: u64) -> Judged {
    match message {
        Message::Text(text) => {
            if text.len() > MAX_MESSAGE_BYTES {
                return Judged::Close(close_code::POLICY, "message too long".into());
            }
            let value: serde_json::Value = match serde_json::from_str(text.as_str()) {
                Ok(v @ serde_json::Value::Object(_)) => v,
                Ok(_) => {
                    return Judged::Close(close_code::INVALID_PAYLOAD, "not a JSON object".into())
                }
                Err(e) => {
                    return Judged::Close(close_code::INVALID_PAYLOAD, format!("not JSON: {e}"))
                }
            };
            // Only the fields a message has (serde ignores extra ones on unit variants).
            let allowed: &[&str] = match value.get("type").and_then(|t| t.as_str()) {
                Some("hello") => &["type", "name"],
                _ => &["type"],
            };
            if let Some(extra) = value
                .as_object()
                .and_then(|o| o.keys().find(|k| !allowed.contains(&k.as_str())))
            {
                return Judged::Close(close_code::POLICY, format!("unknown field `{extra}`"));
            }
            match serde_json::from_value::<FromPage>(value) {
                Ok(FromPage::Hello { .. }) => {
                    Judged::Reply(json!({"type": "welcome", "client": client}))
                }
                Ok(FromPage::Ping) => Judged::Reply(json!({"type": "pong"})),
                Err(e) => Judged::Close(
                    close_code::POLICY,
                    format!("not a message this console takes: {e}"),
                ),
            }
        }
        Message::Binary(_) => {
            Judged::Close(close_code::POLICY, "binary messages are not taken".into())
        }
        // Pings are answered by the library; a close ends the loop below.
        Message::Ping(_) | Message::Pong(_) | Message::Close(_) => Judged::Ignore,
    }
}

/// The close code for a receive error: invalid UTF-8 is 1007, a size limit 1008, the rest of
/// the protocol 1002.
fn close_for(error: &axum::Error) -> u16 {
    use std::error::Error as _;
    match error
        .source()
        .and_then(|s| s.downcast_ref::<tungstenite::Error>())
    {
        Some(tungstenite::Error::Utf8(_)) => close_code::INVALID_PAYLOAD,
        Some(tungstenite::Error::Capacity(_)) => close_code::POLICY,
        _ => close_code::PROTOCOL,
    }
}

async fn session(mut socket: WebSocket, state: AppState) {
    let client = next_client(&state);
    let mut pushes = state.link.subscribe();
    if !send_json(&mut socket, &json!({"type": "welcome", "client": client})).await {
        return;
    }
    if let Some(status) = state.link.latest() {
        let push = super::link::Push::Status {
            status: Box::new(status),
        };
        if !send_json(&mut socket, &push).await {
            return;
        }
    }
    let link = super::link::Push::Link {
        connected: state.link.connected(),
        detail: format!("daemon at {}", state.link.socket().display()),
    };
    if !send_json(&mut socket, &link).await {
        return;
    }
    loop {
        tokio::select! {
            received = socket.recv() => match received {
                None => return,
                Some(Err(e)) => {
                    let code = close_for(&e);
                    return close(socket, code, &e.to_string()).await;
                }
                Some(Ok(Message::Close(_))) => return,
                Some(Ok(message)) => match judge(message, client) {
                    Judged::Reply(v) => {
                        if !send_json(&mut socket, &v).await {
                            return;
                        }
                    }
                    Judged::Close(code, reason) => return close(socket, code, &reason).await,
                    Judged::Ignore => {}
                },
            },
            pushed = pushes.recv() => match pushed {
                Ok(push) => {
                    if !send_json(&mut socket, &push).await {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Lagged(missed)) => {
                    if !send_json(&mut socket, &json!({"type": "lagged", "missed": missed})).await {
                        return;
                    }
                }
                Err(broadcast::error::RecvError::Closed) => return,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn code(m: Message) -> Option<u16> {
        match judge(m, 1) {
            Judged::Close(c, _) => Some(c),
            _ => None,
        }
    }

    #[test]
    fn messages_are_judged() {
        assert!(matches!(
            judge(Message::Text(r#"{"type":"ping"}"#.into()), 1),
            Judged::Reply(v) if v["type"] == "pong"
        ));
        assert!(matches!(
            judge(Message::Text(r#"{"type":"hello","name":"phone"}"#.into()), 7),
            Judged::Reply(v) if v["client"] == 7
        ));
        assert_eq!(
            code(Message::Text("{".into())),
            Some(close_code::INVALID_PAYLOAD)
        );
        assert_eq!(
            code(Message::Text("[1]".into())),
            Some(close_code::INVALID_PAYLOAD)
        );
        assert_eq!(
            code(Message::Text(r#"{"type":"estop"}"#.into())),
            Some(close_code::POLICY)
        );
        assert_eq!(
            code(Message::Text(r#"{"type":"ping","x":1}"#.into())),
            Some(close_code::POLICY)
        );
        assert_eq!(
            code(Message::Binary(vec![1, 2].into())),
            Some(close_code::POLICY)
        );
        let long = format!(r#"{{"type":"hello","name":"{}"}}"#, "x".repeat(5000));
        assert_eq!(code(Message::Text(long.into())), Some(close_code::POLICY));
    }
}
