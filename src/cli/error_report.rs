//! How a failed command tells its user why: the error and each cause once, no backtrace.
//!
//! `anyhow`'s own report (what `main` returning `Err` prints) adds a stack trace whenever
//! `RUST_BACKTRACE` is set, and repeats a cause that the message above it already quotes.
//! A user error (a missing daemon, a bad id) is not a crash: it gets neither. Panics still
//! print their backtrace as Rust does.

use std::fmt::Write as _;

/// The error as people read it: `error: …`, then each cause not already said above it.
pub fn render(error: &anyhow::Error) -> String {
    let mut out = format!("error: {error}");
    let mut said = error.to_string();
    for cause in error.chain().skip(1) {
        let text = cause.to_string();
        if text.is_empty() || said.contains(&text) {
            continue;
        }
        let _ = write!(out, "\n  caused by: {text}");
        said.push('\n');
        said.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context as _;

    #[derive(Debug, thiserror::Error)]
    #[error("cannot connect to {path}: {source}")]
    struct Connect {
        path: String,
        source: std::io::Error,
    }

    #[test]
    fn a_cause_the_message_quotes_is_not_repeated() {
        let e = anyhow::Error::new(Connect {
            path: "/tmp/x".into(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
        let text = render(&e);
        assert_eq!(text.matches("entity not found").count(), 1, "{text}");
        assert!(!text.contains("caused by"), "{text}");
    }

    #[test]
    fn context_and_new_causes_are_listed_once_each() {
        let e: anyhow::Result<()> = Err(anyhow::anyhow!("bad hex digit 'h'"));
        let e = e.context("reading stdin").unwrap_err();
        let text = render(&e);
        assert_eq!(text, "error: reading stdin\n  caused by: bad hex digit 'h'");
    }
}
