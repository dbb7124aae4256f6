//! Who may use the console: the listen address's policy, the access token, and the `Host` and
//! `Origin` checks that keep other web pages out.
//!
//! - On a loopback address (the default) only this machine can connect; a token is optional.
//! - On any other address a token is required: the one given, or one generated at start-up and
//!   printed. Every `/api` request and the WebSocket must carry it (`Authorization: Bearer …`,
//!   `X-Dyret-Token: …`, or `?token=…` in the URL, which is how the page passes it on); the page
//!   itself and its assets load without it, so that opening `http://robot:8080/?token=…` works.
//! - A request whose `Origin` is not this console (another site's page, in a browser on the
//!   operator's laptop) is refused before it does anything; so is one whose `Host` is not the
//!   listen address on loopback (a DNS-rebinding page).
//!
//! Nothing here can loosen the daemon's own safety rules: the console only forwards requests the
//! daemon's control socket would take from any client.

use std::net::SocketAddr;

use axum::http::{header, HeaderMap, StatusCode};

/// Why a request is refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No token, or the wrong one, where one is required (401).
    #[error("this console needs its access token (Authorization: Bearer <token>, or ?token=<token> in the page's URL)")]
    Token,
    /// The `Origin` is not this console (403).
    #[error("cross-origin request from {0:?} refused")]
    Origin(String),
    /// The `Host` is not the listen address (403).
    #[error("Host {0:?} is not this console's address")]
    Host(String),
}

impl Refusal {
    /// The HTTP status to answer with.
    pub fn status(&self) -> StatusCode {
        match self {
            Refusal::Token => StatusCode::UNAUTHORIZED,
            Refusal::Origin(_) | Refusal::Host(_) => StatusCode::FORBIDDEN,
        }
    }
}

/// The console's access policy; see the module documentation.
#[derive(Debug, Clone)]
pub struct Access {
    token: Option<String>,
    loopback: bool,
    port: u16,
}

impl Access {
    /// The policy for listening on `listen` with `token`. Returns the token in force when it
    /// was generated here (not on loopback without one, where none is needed).
    pub fn new(listen: SocketAddr, token: Option<String>) -> (Self, Option<String>) {
        let loopback = listen.ip().is_loopback();
        let (token, generated) = match token {
            Some(t) => (Some(t), None),
            None if loopback => (None, None),
            None => {
                let t = generate_token();
                (Some(t.clone()), Some(t))
            }
        };
        (
            Self {
                token,
                loopback,
                port: listen.port(),
            },
            generated,
        )
    }

    /// Whether requests need the token.
    pub fn needs_token(&self) -> bool {
        self.token.is_some()
    }

    /// Checks a request for the page and its assets: the `Host` only.
    ///
    /// # Errors
    /// [`Refusal::Host`].
    pub fn check_page(&self, headers: &HeaderMap) -> Result<(), Refusal> {
        self.check_host(headers)
    }

    /// Checks a read-only API request: `Host`, then the token.
    ///
    /// # Errors
    /// The first refusal.
    pub fn check_read(&self, headers: &HeaderMap, query: Option<&str>) -> Result<(), Refusal> {
        self.check_host(headers)?;
        self.check_token(headers, query)
    }

    /// Checks a request that changes something (a POST, the WebSocket): `Host`, the token,
    /// then the `Origin`.
    ///
    /// # Errors
    /// The first refusal.
    pub fn check_mutating(&self, headers: &HeaderMap, query: Option<&str>) -> Result<(), Refusal> {
        self.check_host(headers)?;
        self.check_token(headers, query)?;
        self.check_origin(headers)
    }

    fn check_host(&self, headers: &HeaderMap) -> Result<(), Refusal> {
        if !self.loopback {
            // Reached over the network under whatever name: the token guards it.
            return Ok(());
        }
        let host = headers
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or_default();
        let port = self.port;
        let allowed = [
            format!("127.0.0.1:{port}"),
            format!("localhost:{port}"),
            format!("[::1]:{port}"),
        ];
        if allowed.iter().any(|a| a.eq_ignore_ascii_case(host)) {
            Ok(())
        } else {
            Err(Refusal::Host(host.chars().take(100).collect()))
        }
    }

    fn check_token(&self, headers: &HeaderMap, query: Option<&str>) -> Result<(), Refusal> {
        let Some(expected) = &self.token else {
            return Ok(());
        };
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|h| h.to_str().ok())
            .and_then(|h| h.strip_prefix("Bearer "));
        let header_token = headers.get("x-dyret-token").and_then(|h| h.to_str().ok());
        let query_token = query.and_then(|q| {
            q.split('&')
                .find_map(|pair| pair.strip_prefix("token="))
                .map(str::to_owned)
        });
        let offered = [
            bearer.map(str::to_owned),
            header_token.map(str::to_owned),
            query_token,
        ];
        if offered
            .iter()
            .flatten()
            .any(|t| constant_time_eq(t.as_bytes(), expected.as_bytes()))
        {
            Ok(())
        } else {
            Err(Refusal::Token)
        }
    }

    fn check_origin(&self, headers: &HeaderMap) -> Result<(), Refusal> {
        // Browsers send Origin on every cross-origin POST and WebSocket; a client that is no
        // browser (curl, a script) sends none and is judged by the token alone.
        let Some(origin) = headers.get(header::ORIGIN) else {
            return Ok(());
        };
        let origin = origin.to_str().unwrap_or("<not text>");
        let host = headers
            .get(header::HOST)
            .and_then(|h| h.to_str().ok())
            .unwrap_or_default();
        if !host.is_empty() && origin.eq_ignore_ascii_case(&format!("http://{host}")) {
            Ok(())
        } else {
            Err(Refusal::Origin(origin.chars().take(100).collect()))
        }
    }
}

/// 128 random bits as 32 hex digits.
fn generate_token() -> String {
    format!("{:032x}", rand::random::<u128>())
}

/// Compares without stopping at the first difference, so timing does not leak the token.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn headers(pairs: &[(&'static str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_str(v).unwrap());
        }
        h
    }

    #[test]
    fn loopback_needs_no_token_but_checks_host_and_origin() {
        let (a, generated) = Access::new("127.0.0.1:8080".parse().unwrap(), None);
        assert!(generated.is_none());
        assert!(!a.needs_token());
        let ok = headers(&[("host", "127.0.0.1:8080")]);
        assert_eq!(a.check_mutating(&ok, None), Ok(()));
        assert_eq!(
            a.check_mutating(&headers(&[("host", "localhost:8080")]), None),
            Ok(())
        );
        // A DNS-rebinding page reaches 127.0.0.1 under its own name.
        let rebinding = headers(&[("host", "evil.example:8080")]);
        assert!(matches!(a.check_page(&rebinding), Err(Refusal::Host(_))));
        let same = headers(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://127.0.0.1:8080"),
        ]);
        assert_eq!(a.check_mutating(&same, None), Ok(()));
        let other = headers(&[
            ("host", "127.0.0.1:8080"),
            ("origin", "http://evil.example"),
        ]);
        let refused = a.check_mutating(&other, None).unwrap_err();
        assert_eq!(refused.status(), StatusCode::FORBIDDEN);
        // Reading is not judged by Origin.
        assert_eq!(a.check_read(&other, None), Ok(()));
    }

    #[test]
    fn other_addresses_get_a_generated_token() {
        let (a, generated) = Access::new("0.0.0.0:8080".parse().unwrap(), None);
        let token = generated.expect("a token is generated");
        assert_eq!(token.len(), 32);
        assert!(a.needs_token());
        let none = headers(&[("host", "robot:8080")]);
        assert_eq!(a.check_mutating(&none, None), Err(Refusal::Token));
        assert_eq!(a.check_read(&none, None), Err(Refusal::Token));
        assert_eq!(Refusal::Token.status(), StatusCode::UNAUTHORIZED);
        let bearer = format!("Bearer {token}");
        let with = headers(&[("host", "robot:8080"), ("authorization", &bearer)]);
        assert_eq!(a.check_mutating(&with, None), Ok(()));
        let query = format!("a=1&token={token}");
        assert_eq!(a.check_mutating(&none, Some(&query)), Ok(()));
        let wrong = headers(&[("host", "robot:8080"), ("x-dyret-token", "0123")]);
        assert_eq!(a.check_mutating(&wrong, None), Err(Refusal::Token));
        // The token does not excuse a foreign page.
        let foreign = headers(&[
            ("host", "robot:8080"),
            ("authorization", &bearer),
            ("origin", "http://evil.example"),
        ]);
        assert!(matches!(
            a.check_mutating(&foreign, None),
            Err(Refusal::Origin(_))
        ));
        // A given token is kept, and none is generated.
        let (b, generated) = Access::new("0.0.0.0:1".parse().unwrap(), Some("s3cret".into()));
        assert!(generated.is_none() && b.needs_token());
    }
}
