//! The console's page and scripts, built into the binary so it works with no internet
//! connection and no files beside it.
//!
//! `three.bundle.min.js` is three.js (MIT licence, `three.LICENSE.txt`) cut down to what the
//! replay uses and minified; `scripts/console-assets/build.sh` rebuilds it from the versions
//! pinned there.

/// The page.
pub const INDEX_HTML: &str = include_str!("assets/index.html");

/// The asset `name` (under `/assets/`): its MIME type and bytes.
pub fn asset(name: &str) -> Option<(&'static str, &'static [u8])> {
    let found: (&str, &[u8]) = match name {
        "console.js" => ("text/javascript", include_bytes!("assets/console.js")),
        "replay.js" => ("text/javascript", include_bytes!("assets/replay.js")),
        "console.css" => ("text/css", include_bytes!("assets/console.css")),
        "three.bundle.min.js" => (
            "text/javascript",
            include_bytes!("assets/three.bundle.min.js"),
        ),
        "three.LICENSE.txt" => (
            "text/plain; charset=utf-8",
            include_bytes!("assets/three.LICENSE.txt"),
        ),
        _ => return None,
    };
    Some(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_names_only_assets_that_exist() {
        for name in [
            "console.js",
            "console.css",
            "three.bundle.min.js",
            "replay.js",
        ] {
            assert!(asset(name).is_some(), "{name}");
        }
        assert!(INDEX_HTML.contains("/assets/console.js"));
        assert!(asset("../Cargo.toml").is_none());
        // The licence travels with the library.
        let (_, licence) = asset("three.LICENSE.txt").unwrap();
        assert!(std::str::from_utf8(licence).unwrap().contains("MIT"));
    }
}
